#!/usr/bin/env python3
"""scenario_variant.py SRC_DIR DST_DIR 'key = value' ...: copies the scenario files of SRC_DIR to
DST_DIR with the given keys set in their [daemon.estimator] table (added when missing, replacing a
key already there). Used for the estimator variants of docs/method.md section 3a."""
import sys, os, re, shutil
src, dst, kvs = sys.argv[1], sys.argv[2], sys.argv[3:]
os.makedirs(dst, exist_ok=True)
for fn in sorted(os.listdir(src)):
    if not fn.endswith(".toml"): continue
    s = open(os.path.join(src, fn)).read()
    keys = [kv.split("=")[0].strip() for kv in kvs]
    if "[daemon.estimator]" in s:
        head, rest = s.split("[daemon.estimator]", 1)
        # drop existing keys we override
        lines = rest.split("\n")
        out = []
        insec = True
        for i, l in enumerate(lines):
            if i > 0 and l.startswith("["): insec = False
            if insec and any(re.match(rf"\s*{k}\s*=", l) for k in keys): continue
            out.append(l)
        s = head + "[daemon.estimator]\n" + "\n".join(kvs) + "\n".join(out)
    else:
        s = s.rstrip("\n") + "\n\n[daemon.estimator]\n" + "\n".join(kvs) + "\n"
    open(os.path.join(dst, fn), "w").write(s)
