#!/usr/bin/env python3
"""The library layering of zhskin (docs/architecture.md), checked on the source tree.

Every public header lives in include/zhskin/<library>/, and each library includes only the
headers of itself and the libraries below it:

    runtime  <-  gl            (runtime: no assimp, Embree, OpenGL or offline header)
    runtime  <-  offline  <-  mpi

Checked: the headers in include/zhskin/<lib>/ and the sources in src/<lib>/ (recursively).
Prints `path:line: <lib> includes <header>` for every violation, `path: header outside a
library folder` for a flat header, and exits 1 if any; `--self-test` checks that a made-up
violation is caught.
"""
import os
import re
import sys
import tempfile

ALLOWED = {
    'runtime': {'runtime'},
    'gl': {'runtime', 'gl'},
    'offline': {'runtime', 'offline'},
    'mpi': {'runtime', 'offline', 'mpi'},
}
# Third-party headers a library must not see, by library.
FORBIDDEN_EXTERNAL = {
    'runtime': ('assimp/', 'embree3/', 'epoxy/', 'EGL/', 'GLFW/', 'mpi.h'),
    'gl': ('assimp/', 'embree3/', 'mpi.h'),
}
INCLUDE = re.compile(r'^\s*#\s*include\s*[<"]([^>"]+)[>"]')


def library_files(root):
    for lib in ALLOWED:
        for base in (os.path.join(root, 'include', 'zhskin', lib), os.path.join(root, 'src', lib)):
            for dirpath, _, names in os.walk(base):
                for n in sorted(names):
                    if n.endswith(('.hpp', '.cpp', '.inl', '.h')):
                        yield lib, os.path.join(dirpath, n)


def check(root):
    problems = []
    flat = os.path.join(root, 'include', 'zhskin')
    if os.path.isdir(flat):
        for n in sorted(os.listdir(flat)):
            p = os.path.join(flat, n)
            if os.path.isfile(p):
                problems.append(f'{os.path.relpath(p, root)}: header outside a library folder')
            elif n not in ALLOWED:
                problems.append(f'{os.path.relpath(p, root)}: unknown library folder')
    for lib, path in library_files(root):
        with open(path, encoding='utf-8', errors='replace') as f:
            for line_no, line in enumerate(f, 1):
                m = INCLUDE.match(line)
                if not m:
                    continue
                header = m.group(1)
                rel = os.path.relpath(path, root)
                if header.startswith('zhskin/'):
                    parts = header.split('/')
                    if len(parts) < 3 or parts[1] not in ALLOWED[lib]:
                        problems.append(f'{rel}:{line_no}: {lib} includes {header}')
                elif header.startswith(FORBIDDEN_EXTERNAL.get(lib, ())):
                    problems.append(f'{rel}:{line_no}: {lib} includes {header}')
    return problems


def self_test():
    with tempfile.TemporaryDirectory() as root:
        os.makedirs(os.path.join(root, 'include', 'zhskin', 'runtime'))
        os.makedirs(os.path.join(root, 'src', 'runtime'))
        with open(os.path.join(root, 'include', 'zhskin', 'runtime', 'a.hpp'), 'w') as f:
            f.write('#include "zhskin/runtime/b.hpp"\n')
        with open(os.path.join(root, 'src', 'runtime', 'a.cpp'), 'w') as f:
            f.write('#include "zhskin/runtime/a.hpp"\n#include "zhskin/offline/bake.hpp"\n#include <embree3/rtcore.h>\n')
        with open(os.path.join(root, 'include', 'zhskin', 'flat.hpp'), 'w') as f:
            f.write('\n')
        got = check(root)
        want = ['include/zhskin/flat.hpp: header outside a library folder',
                'src/runtime/a.cpp:2: runtime includes zhskin/offline/bake.hpp',
                'src/runtime/a.cpp:3: runtime includes embree3/rtcore.h']
        if got != want:
            print('self-test failed:\n  got  ' + '\n       '.join(got) + '\n  want ' + '\n       '.join(want))
            return 1
    print('self-test: the three made-up violations are reported')
    return 0


def main():
    if sys.argv[1:] == ['--self-test']:
        return self_test()
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), '..')
    problems = check(root)
    for p in problems:
        print(p)
    if problems:
        print(f'{len(problems)} layering violations (docs/architecture.md)')
        return 1
    print('layering: every header in a library folder, every include from the same or a lower library')
    return 0


if __name__ == '__main__':
    sys.exit(main())
