#!/usr/bin/env python3
"""scenario_variant.py [--table NAME] SRC_DIR DST_DIR 'key = value' ...: copies the scenario files
of SRC_DIR to DST_DIR with the given keys set in their [daemon.NAME] table (default estimator;
added when missing, replacing a key already there). Used for the estimator variants of
docs/method.md section 3a and the adaptive network's of section 11 (--table mapping)."""
import sys, os, re, shutil
args = sys.argv[1:]
table = "estimator"
if args and args[0] == "--table":
    table, args = args[1], args[2:]
src, dst, kvs = args[0], args[1], args[2:]
sec = f"[daemon.{table}]"
os.makedirs(dst, exist_ok=True)
for fn in sorted(os.listdir(src)):
    if not fn.endswith(".toml"): continue
    s = open(os.path.join(src, fn)).read()
    keys = [kv.split("=")[0].strip() for kv in kvs]
    if sec in s:
        head, rest = s.split(sec, 1)
        # drop existing keys we override
        lines = rest.split("\n")
        out = []
        insec = True
        for i, l in enumerate(lines):
            if i > 0 and l.startswith("["): insec = False
            if insec and any(re.match(rf"\s*{k}\s*=", l) for k in keys): continue
            out.append(l)
        s = head + sec + "\n" + "\n".join(kvs) + "\n".join(out)
    else:
        s = s.rstrip("\n") + "\n\n" + sec + "\n" + "\n".join(kvs) + "\n"
    open(os.path.join(dst, fn), "w").write(s)
