#!/usr/bin/env python3
"""Module-level import graph of the hairblend library, from its `use crate::` lines.

Usage: python3 tools/module_graph.py [--tests] [--paths] [--mermaid [--scc]] [SRC_DIR]

Nodes are the library's top-level modules (the `mod` lines of src/lib.rs). An edge
A -> B means that some file of module A (src/A.rs, or src/A/mod.rs and every file
under src/A/) has a `use crate::B...` statement (grouped forms such as
`use crate::{b::X, c::Y};` give one edge per top-level module named). A name that
lib.rs re-exports (`pub use error::Place;` makes `crate::Place`) counts as its
module. Imports of a module by itself are not edges. Only `use` statements count:
a fully qualified path in an expression (`crate::plate::bins(..)`) is not an
import and is left out, unless `--paths` is given, which adds an edge for every
line of code naming `crate::B` outside a `use` statement.

By default test code is left out: files named `tests.rs` and every inline
`#[cfg(test)] mod NAME { ... }` block (braces matched line by line; the crate keeps
its unit tests there). `--tests` puts it back.

Output: the edge list (with how many statements or lines back each edge, when more than one), the
strongly connected components with more than one module, and the number of
elementary import cycles (every closed path that visits no module twice, counted
once, by Johnson's algorithm), each listed when there are few. `--mermaid` prints
the graph as a Mermaid `graph LR` block instead of the edge list; with `--scc`, only
the edges inside the strongly connected components (where the cycles are).

The binaries (src/main.rs with src/cli.rs, tools/*.rs) are separate crates that
import the library as `hairblend::`; they cannot take part in a cycle and are left
out.
"""

import os
import re
import sys
from collections import defaultdict

USE_RE = re.compile(r"^\s*(?:pub(?:\([^)]*\))?\s+)?use\s+crate::")
MOD_RE = re.compile(r"^\s*(?:pub(?:\([^)]*\))?\s+)?mod\s+([A-Za-z_][A-Za-z0-9_]*)\s*;")
REEXPORT_RE = re.compile(r"^\s*pub\s+use\s+([A-Za-z_][A-Za-z0-9_]*)::(.+);")


def strip_comment(line):
    i = line.find("//")
    return line if i < 0 else line[:i]


def lib_modules(src):
    """The top-level modules declared in lib.rs and the names lib.rs re-exports."""
    return declared_modules(os.path.join(src, "lib.rs"))


def declared_modules(path):
    """The `mod` lines of a module file and the names its `pub use child::...` re-export."""
    modules, reexports = [], {}
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = strip_comment(line)
            m = MOD_RE.match(line)
            if m:
                modules.append(m.group(1))
                continue
            m = REEXPORT_RE.match(line)
            if m:
                for name in top_level_items(m.group(2)):
                    reexports[name.split(" as ")[-1].strip()] = m.group(1)
    return modules, reexports


def node_files(src, node):
    """The files of a node: `a` is src/a.rs or src/a/ (less its group children);
    `g::c` is src/g/c.rs or src/g/c/."""
    parts = node.split("::")
    base = os.path.join(src, *parts)
    files = []
    if os.path.isfile(base + ".rs"):
        files.append(base + ".rs")
    if os.path.isdir(base):
        skip = set()
        if len(parts) == 1 and node in GROUPS:
            skip = {c for c in GROUP_CHILDREN[node]}
        for root, dirs, names in os.walk(base):
            if root == base:
                dirs[:] = [d for d in dirs if d not in skip]
                names = [n for n in names if n[:-3] not in skip]
            files.extend(os.path.join(root, n) for n in sorted(names) if n.endswith(".rs"))
    return sorted(files)


# Folders whose child modules are nodes of their own (the frame's stages, the
# ingest modules, ...); the folder's mod.rs is then the group's own node.
GROUPS = ("render", "ingest", "files", "image")
GROUP_CHILDREN = {}
GROUP_REEXPORTS = {}

# The declared data-flow order, lowest first. An import of a node later in this list
# runs back up.
ORDER = [
    "error", "hash", "geom", "console", "cancel", "memory",
    "files::mmap", "files::litter", "files::destination", "files::atomic", "files",
    "animation", "camera", "shading", "image::preview", "image::region", "image", "image::header_order", "image::sink", "image::merge",
    "ingest::format", "ingest::mesh", "ingest::import", "ingest::hairgen", "ingest::export",
    "ingest::info", "ingest::convert", "ingest",
    "scene",
    "render::settings", "render::coverage", "render::tiles", "render::record", "render::spill",
    "render::error", "render::raster", "render::setup", "render::frustum", "render::cull", "render::shadow",
    "render::fingerprint", "render::reuse", "render::plate", "render::shade", "render::project", "render::bands", "render::sort",
    "render::blend", "render::footprint", "render", "render::motion",
    "sequence", "reference", "metrics", "fuzz",
]


def resolve(first, rest, reexports):
    """The node a path `crate::first::rest...` names."""
    if first in GROUPS:
        child = re.split(r"::|\s", rest.strip(), maxsplit=1)[0].strip("{} ") if rest else ""
        if child in GROUP_CHILDREN[first]:
            return f"{first}::{child}"
        if child in GROUP_REEXPORTS[first]:
            return f"{first}::{GROUP_REEXPORTS[first][child]}"
        return first
    return reexports.get(first, first)


def top_level_items(tree):
    """`a::B` -> ['a::B']; `{a::B, c::{D, E}}` -> ['a::B', 'c::{D, E}']."""
    tree = tree.strip()
    if not tree.startswith("{"):
        return [tree]
    inner, items, depth, cur = tree[1:-1], [], 0, ""
    for ch in inner:
        if ch == "{":
            depth += 1
        elif ch == "}":
            depth -= 1
        if ch == "," and depth == 0:
            items.append(cur.strip())
            cur = ""
        else:
            cur += ch
    if cur.strip():
        items.append(cur.strip())
    return items


INLINE_MOD_RE = re.compile(r"^\s*(?:pub(?:\([^)]*\))?\s+)?mod\s+\w+\s*\{")
PATH_RE = re.compile(r"(?<![A-Za-z0-9_:])crate::([A-Za-z_][A-Za-z0-9_]*)((?:::[A-Za-z_][A-Za-z0-9_]*)*)")


def code_lines(path, with_tests):
    """The file's lines with comments removed and, unless `with_tests`, its
    `#[cfg(test)] mod NAME { ... }` blocks blanked."""
    if not with_tests and os.path.basename(path) == "tests.rs":
        return []
    with open(path, encoding="utf-8") as f:
        lines = [strip_comment(l) for l in f]
    if with_tests:
        return lines
    out, i = [], 0
    while i < len(lines):
        line = lines[i]
        if line.strip() == "#[cfg(test)]":
            j = next((k for k in range(i + 1, len(lines)) if lines[k].strip()), None)
            if j is not None and INLINE_MOD_RE.match(lines[j]):
                depth, k = 0, j
                while k < len(lines):
                    depth += lines[k].count("{") - lines[k].count("}")
                    k += 1
                    if depth <= 0:
                        break
                out.extend([""] * (k - i))
                i = k
                continue
        out.append(line)
        i += 1
    return out


def use_statements(lines):
    """Every `use crate::...;` statement (joined across lines), as the text after `crate::`,
    and the lines that are not part of a `use crate::` statement."""
    out, rest, i = [], [], 0
    while i < len(lines):
        line = lines[i]
        if USE_RE.match(line):
            stmt = line
            while ";" not in stmt and i + 1 < len(lines):
                i += 1
                stmt += " " + lines[i].strip()
            out.append(stmt.split("crate::", 1)[1].split(";", 1)[0])
        else:
            rest.append(line)
        i += 1
    return out, rest


# What each edge's `use` statements import, for the report on cycles.
names = defaultdict(set)


def expand_items(body):
    """`render::{cull::X, tiles::Tiles}` -> ['render::cull::X', 'render::tiles::Tiles']."""
    out = []
    for item in top_level_items(body):
        head, sep, tail = item.partition("::")
        if sep and tail.strip().startswith("{"):
            out.extend(f"{head}::{t}" for t in top_level_items(tail.strip()))
        else:
            out.append(item)
    return out


def build_graph(src, with_tests, with_paths=False):
    modules, reexports = lib_modules(src)
    for g in GROUPS:
        mod = os.path.join(src, g, "mod.rs")
        GROUP_CHILDREN[g], GROUP_REEXPORTS[g] = declared_modules(mod) if os.path.isfile(mod) else ([], {})
    nodes = []
    for m in modules:
        nodes.append(m)
        if m in GROUPS:
            nodes.extend(f"{m}::{c}" for c in GROUP_CHILDREN[m])
    known = set(modules)
    edges = defaultdict(int)
    unresolved = []
    names.clear()
    for m in nodes:
        group = m.split("::")[0] if "::" in m else None
        for path in node_files(src, m):
            uses, rest = use_statements(code_lines(path, with_tests))
            # `use super::x` in a file right under a group folder names the group (at
            # the file's top level: inside an inline `mod tests`, `super` is the file).
            direct = group and os.path.dirname(path) == os.path.join(src, group)
            if direct:
                for line in rest:
                    sm = re.match(r"^(?:pub(?:\([^)]*\))?\s+)?use\s+super::(.+);", line)
                    if sm:
                        uses.append(f"{group}::{sm.group(1)}")
            if with_paths:
                for line in rest:
                    for first, tail in set(PATH_RE.findall(line)):
                        if first in known or first in reexports:
                            t = resolve(first, tail.lstrip(":"), reexports)
                            if t != m:
                                edges[(m, t)] += 1
            for body in uses:
                targets = set()
                for item in expand_items(body):
                    first, _, tail = item.strip().partition("::")
                    first = first.strip()
                    if first in known or first in reexports:
                        targets.add(resolve(first, tail, reexports))
                    else:
                        unresolved.append((path, item))
                for t in targets:
                    if t != m:
                        edges[(m, t)] += 1
                        names[(m, t)].add(body.strip())
    return nodes, edges, unresolved


def sccs(nodes, adj):
    """Tarjan's strongly connected components."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in adj[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in nodes:
        if v not in index:
            visit(v)
    return out


def elementary_cycles(nodes, adj, limit=100000):
    """Elementary cycles (Johnson 1975), each once, rooted at its least node in `nodes` order."""
    order = {v: i for i, v in enumerate(nodes)}
    cycles = []
    for s in nodes:
        # Johnson: cycles through s using only nodes >= s.
        sub = {v: [w for w in adj[v] if order[w] >= order[s]] for v in nodes if order[v] >= order[s]}
        blocked, bmap, path = set(), defaultdict(set), []

        def unblock(u):
            blocked.discard(u)
            while bmap[u]:
                w = bmap[u].pop()
                if w in blocked:
                    unblock(w)

        def circuit(v):
            found = False
            path.append(v)
            blocked.add(v)
            for w in sub[v]:
                if w == s:
                    cycles.append(list(path))
                    found = True
                    if len(cycles) >= limit:
                        raise OverflowError
                elif w not in blocked:
                    if circuit(w):
                        found = True
            if found:
                unblock(v)
            else:
                for w in sub[v]:
                    bmap[w].add(v)
            path.pop()
            return found

        try:
            circuit(s)
        except OverflowError:
            return cycles, True
    return cycles, False


def main(argv):
    with_tests = "--tests" in argv
    with_paths = "--paths" in argv
    mermaid = "--mermaid" in argv
    args = [a for a in argv if not a.startswith("--")]
    src = args[0] if args else os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src")
    modules, edges, unresolved = build_graph(src, with_tests, with_paths)
    adj = defaultdict(list)
    for (a, b) in sorted(edges):
        adj[a].append(b)
    for m in modules:
        adj.setdefault(m, [])

    what = "library code and its unit tests" if with_tests else "library code, tests left out"
    if with_paths:
        what += "; `use crate::` lines and `crate::` paths in code"
    else:
        what += "; `use crate::` lines only"
    print(f"# module graph of {os.path.relpath(src)} ({what})")
    print(f"# {len(modules)} modules, {len(edges)} edges")
    comps = [c for c in sccs(modules, adj) if len(c) > 1]
    if mermaid:
        comp_of = {m: i for i, c in enumerate(comps) for m in c}
        only_scc = "--scc" in argv
        ident = lambda n: n.replace("::", "_")
        print("```mermaid")
        print("graph TD")
        for g in GROUPS:
            members = [m for m in modules if m == g or m.startswith(g + "::")]
            if members:
                print(f"    subgraph {g}_folder[\"{g}/\"]")
                for m in members:
                    label = m.split("::", 1)[1] if "::" in m else "mod.rs"
                    print(f"        {ident(m)}[\"{label}\"]")
                print("    end")
        for (a, b) in sorted(edges):
            if not only_scc or (a in comp_of and comp_of.get(a) == comp_of.get(b)):
                print(f"    {ident(a)} --> {ident(b)}")
        print("```")
    else:
        width = max(len(m) for m in modules)
        for m in modules:
            outs = ", ".join(f"{b}" + (f"×{edges[(m, b)]}" if edges[(m, b)] > 1 else "") for b in adj[m])
            print(f"{m:<{width}} -> {outs if outs else '(nothing)'}")
        used_by = defaultdict(list)
        for (a, b) in edges:
            used_by[b].append(a)
        leaves = [m for m in modules if not adj[m]]
        unused = [m for m in modules if not used_by[m]]
        print(f"# imports nothing of the crate: {', '.join(leaves)}")
        print(f"# imported by no module (entry points or used only by the binaries): {', '.join(unused)}")
    for path, item in unresolved:
        print(f"# unresolved: {path}: crate::{item}")

    rank = {n: i for i, n in enumerate(ORDER)}
    unranked = [m for m in modules if m not in rank]
    if unranked:
        print(f"# not in the declared order (tools/module_graph.py ORDER): {', '.join(unranked)}")
    up = sorted((a, b) for (a, b) in edges if a in rank and b in rank and rank[b] > rank[a])
    print(f"# imports running back up the declared data-flow order: {len(up)}")
    for a, b in up:
        print(f"#   {a} -> {b}: {'; '.join(sorted(names[(a, b)]))}")
    cycles, truncated = elementary_cycles(modules, adj)
    print(f"# strongly connected components with more than one module: {len(comps)}")
    for c in comps:
        print(f"#   {{{', '.join(c)}}}")
        for (a, b) in sorted(edges):
            if a in c and b in c:
                what = "; ".join(sorted(names[(a, b)])) or "paths in code"
                print(f"#     {a} -> {b}: {what}")
    more = "at least " if truncated else ""
    print(f"# import cycles (elementary): {more}{len(cycles)}")
    if len(cycles) <= 40:
        for c in sorted(cycles, key=lambda c: (len(c), c)):
            print(f"#   {' -> '.join(c + [c[0]])}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
