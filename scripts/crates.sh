#!/usr/bin/env bash
# The picture of the workspace's crates and their gcnloc dependencies (normal dependencies
# only), made from the Cargo.toml files through `cargo metadata`: docs/crates.svg. An edge
# that a path through other crates already implies is left out of the picture (Graphviz's
# `tred`), so each crate shows what it adds; `--dot` prints every edge.
#   scripts/crates.sh            # writes docs/crates.svg (needs Graphviz's dot)
#   scripts/crates.sh --dot      # prints the digraph
set -euo pipefail
cd "$(dirname "$0")/.."
digraph=$(cargo metadata --no-deps --format-version 1 | python3 -c '
import json, sys
m = json.load(sys.stdin)
names = {p["name"] for p in m["packages"]}
root = m["workspace_root"]
# The libraries are the crates under shared/, the processes those under services/.
lib = {p["name"] for p in m["packages"] if p["manifest_path"].startswith(root + "/shared/")}
print("digraph crates {")
print("  rankdir=BT; node [shape=box, fontname=\"DejaVu Sans\", fontsize=11];")
for p in sorted(m["packages"], key=lambda p: p["name"]):
    if p["name"] == "gcnloc-tests":
        continue
    style = "rounded,filled" if p["name"] in lib else "filled"
    colour = "#e8f0fe" if p["name"] in lib else "#fff4e0"
    heavy = [d["name"] for d in p["dependencies"] if d["kind"] is None and d["name"] in ("opencv", "zenoh")]
    label = p["name"] + ("\\n(" + ", ".join(heavy) + ")" if heavy else "")
    name = p["name"]
    print(f"  \"{name}\" [label=\"{label}\", style=\"{style}\", fillcolor=\"{colour}\"];")
    for d in p["dependencies"]:
        if d["kind"] is None and d["name"] in names:
            dep = d["name"]
            print(f"  \"{name}\" -> \"{dep}\";")
print("}")
')
if [[ "${1:-}" == "--dot" ]]; then
    echo "$digraph"
else
    echo "$digraph" | tred | dot -Tsvg -o docs/crates.svg
    echo "wrote docs/crates.svg"
fi
