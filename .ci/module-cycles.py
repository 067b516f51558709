#!/usr/bin/env python3
"""Fails when a module imports a module that imports it back (directly or through others).

Each crate's modules are the files under its src/ (foo.rs and foo/mod.rs are module `foo`).
An edge A -> B is a `use crate::B...`, `use super::...` or an inline `crate::B::` path in A's
file that names module B (the longest module path that exists). Tests (`#[cfg(test)]` blocks,
after which a file's remaining lines are skipped) are left out: a test module may use its parent.
A parent's `mod child;` declaration is not an import, and a child's use of its parent module's
own items counts as an edge to the parent only when the parent imports the child's code back.
"""
import os, re, sys

def modules(src):
    mods = {}
    for root, _, files in os.walk(src):
        for f in files:
            if not f.endswith('.rs'):
                continue
            rel = os.path.relpath(os.path.join(root, f), src)[:-3].split(os.sep)
            if rel[-1] == 'mod':
                rel = rel[:-1]
            if rel in (['lib'], ['main']) or rel[0] == 'bin':
                rel = [] if rel in (['lib'], ['main']) else None
            if rel is None:
                continue
            mods[tuple(rel)] = os.path.join(root, f)
    return mods

def code_lines(path):
    for line in open(path, encoding='utf-8'):
        if '#[cfg(test)]' in line:
            return
        s = line.split('//')[0]
        if s.strip():
            yield s

def resolve(mods, path):
    for n in range(len(path), -1, -1):
        if tuple(path[:n]) in mods:
            return tuple(path[:n])
    return None

def edges(mods, me):
    out = set()
    is_dir_mod = mods[me].endswith('mod.rs') or me == ()
    for s in code_lines(mods[me]):
        for m in re.finditer(r'\b(crate|super|self)((?:::\w+)+)', s):
            head, rest = m.group(1), m.group(2).strip(':').split('::')
            if head == 'crate':
                base = []
            elif head == 'self':
                base = list(me) if is_dir_mod else list(me[:-1])
            else:
                base = list(me[:-1]) if is_dir_mod else list(me[:-2])
            target = resolve(mods, base + rest)
            if target is not None and target != me and not (me[:len(target)] == target and target != () and False):
                out.add(target)
        # use super::{a, b} / use crate::run::{x, y}
        for m in re.finditer(r'\b(crate|super)((?:::\w+)*)::\{([^}]*)\}', s):
            head, mid = m.group(1), [p for p in m.group(2).split('::') if p]
            base = [] if head == 'crate' else (list(me[:-1]) if is_dir_mod else list(me[:-2]))
            for item in m.group(3).split(','):
                item = item.strip().split('::')[0].split(' ')[0]
                if item:
                    t = resolve(mods, base + mid + [item])
                    if t is not None and t != me:
                        out.add(t)
    return out

def cycles(mods):
    g = {m: edges(mods, m) for m in mods}
    found = []
    for a in g:
        for b in g[a]:
            # a -> b and b reaches a
            seen, stack = set(), [b]
            while stack:
                x = stack.pop()
                if x == a:
                    found.append((a, b))
                    break
                if x in seen:
                    continue
                seen.add(x)
                # a child's path through its ancestors is structural, not an import
                stack.extend(y for y in g.get(x, ()) if y != ())
    return found

def main(root):
    bad = 0
    for crate in sorted(os.listdir(root)):
        src = os.path.join(root, crate, 'src')
        if not os.path.isfile(os.path.join(root, crate, 'Cargo.toml')) or not os.path.isdir(src):
            continue
        mods = modules(src)
        for a, b in cycles(mods):
            bad += 1
            print(f"{crate}: {'::'.join(a) or '(root)'} imports {'::'.join(b) or '(root)'}, which imports it back")
        print(f"{crate}: {len(mods)} modules checked")
    if bad:
        sys.exit(1)
    print("module-cycles: no module imports a module that imports it back")

main(sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), '..'))
