#!/usr/bin/env python3
"""compare_tables.py OLD.md NEW.md: compares two `handeyectl scenario compare` tables row by row
(steady-state mean, RMS and its ratio, in view); rows more than 10 % worse are marked <<<."""
import re, sys
def parse(path):
    rows = {}
    for line in open(path):
        m = re.match(r"\| \[([^\]]+)\]\([^)]*\) \| ([^|]+) \|(.*)", line)
        if not m: continue
        cells = [c.strip() for c in m.group(3).split("|")]
        # Settling, Overshoot, SS mean, SS max, RMS, Max, In view, Peak
        rows[(m.group(1), m.group(2).strip())] = (cells[2], cells[4], cells[6])
    return rows
a, b = parse(sys.argv[1]), parse(sys.argv[2])
def f(x):
    try: return float(x)
    except: return float('nan')
print(f"{'scenario':34} {'controller':26} {'SSold':>9} {'SSnew':>9} {'RMSold':>9} {'RMSnew':>9} {'ratio':>6}")
for k in b:
    if k not in a: 
        print(k, "new only", b[k]); continue
    o, n = a[k], b[k]
    r = f(n[1]) / f(o[1]) if f(o[1]) else float('nan')
    flag = " <<<" if r > 1.1 else (" ++" if r < 0.9 else "")
    if o[2] != n[2]: flag += f" view {o[2]}->{n[2]}"
    print(f"{k[0][:34]:34} {k[1][:26]:26} {o[0]:>9} {n[0]:>9} {o[1]:>9} {n[1]:>9} {r:6.2f}{flag}")
