import re,sys
rows=[]
for line in open(sys.argv[1]):
    m=re.match(r'(\S+) s(\d): exc ([\d.]+) m; true (None|Some\(([\d.]+)\)) s; DRIFTING (None|Some\(\(([\d.]+), ([\d.e-]+)\)\)); stopped (None|Some\(\(([\d.]+), \d+, (\d+)\)\)); (\d+) invalid frames while collecting; first estimate at (None|Some\(([\d.]+)\)) s',line)
    if not m: print("??",line.strip(),file=sys.stderr); continue
    name,seed,exc=m[1],int(m[2]),float(m[3])
    true=float(m[5]) if m[5] else None
    dr=float(m[7]) if m[7] else None
    de=float(m[8]) if m[8] else None
    st=float(m[10]) if m[10] else None
    n=int(m[11]) if m[11] else None
    inv=int(m[12]); fe=float(m[14]) if m[14] else None
    rows.append((name,seed,exc,true,dr,de,st,n,inv,fe))
f=lambda x,d=2: '–' if x is None else f'{x:.{d}f}'
print('| Plant | Seed | First estimate [s] | True drift > 5 mm/s [s] | First DRIFTING [s] (\\|e\\| [mm/s]) | Late by [s] | Stopped [s] (samples) | Largest true excursion [m] | Invalid frames |')
print('|---|---|---|---|---|---|---|---|---|')
late=[];miss=[];false=[]
for (name,seed,exc,true,dr,de,st,n,inv,fe) in rows:
    lb='–'
    if true is not None and dr is not None:
        l=dr-true; lb=f'{l:+.2f}'; late.append(l)
        if l>1: miss.append((name,seed,l))
    elif true is not None and dr is None: lb='never reported'; miss.append((name,seed,None))
    print(f'| `{name}` | {seed} | {f(fe)} | {f(true)} | {f(dr)}' + (f' ({de*1e3:.1f})' if de else '') + f' | {lb} | ' + (f'{st:.2f} ({n})' if st else 'not stopped') + f' | {exc:.4f} | {inv} |')
print(file=sys.stderr)
print('drifting runs with true:',len(late),'within 1s:',sum(1 for l in late if l<=1),'before:',sum(1 for l in late if l<=0),'misses',miss,'max late',max(late),file=sys.stderr)
