#!/usr/bin/env python3
"""Folder-level include graph (docs/design.md): for each process folder, how many #include lines
name a header of each other folder. Usage: tools/include_graph.py [ROOT]"""
import os, re, sys, collections
root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..")
folders = ["common", "proto", "renderer", "scorer", "prior", "coordinator", "tools"]
inc = re.compile(r'#include "([^"]+)"')
edges = collections.Counter()
for f in folders:
    for dp, _, files in os.walk(os.path.join(root, f)):
        if "node_modules" in dp or "/models" in dp: continue
        for name in files:
            if not name.endswith((".cc", ".h")): continue
            for line in open(os.path.join(dp, name), errors="replace"):
                m = inc.match(line.strip())
                if not m: continue
                target = m.group(1).split("/")[0]
                if target == "paintbrush" or target == "grpc": target = "proto"
                if target in folders and target != f:
                    edges[(f, target)] += 1
for (a, b), n in sorted(edges.items()):
    print(f"{a} -> {b}: {n}")
