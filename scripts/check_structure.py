#!/usr/bin/env python3
"""Structure check (issue 19): no source file over 600 lines, no function over 120 lines.

Scans the C++ sources under src/, include/ and apps/ (.cpp, .hpp, .h, .inl) and prints one line
per offender:

    path:line: file is N lines (max 600)
    path:line: function NAME is N lines (max 120)

and exits 1 when there is any; 0 otherwise. Tests (tests/, bench/, fuzz/) are not checked.

The scan is a brace matcher, not a parser: comments, string and character literals (raw strings
included) and preprocessor lines are blanked first; then a `{` at namespace level or inside a
class body whose header (the text since the previous `;`, `{` or `}`) ends with `)` and
optional qualifiers (const, noexcept, override, final, mutable, &, &&, -> type) opens a function
body. A function's length runs from the line of its name to the line of its closing brace.

Usage:
    scripts/check_structure.py [--root DIR]   check the tree (default: this script's repository)
    scripts/check_structure.py --no-allow-list   the same, listing the allow-listed offenders too
    scripts/check_structure.py --self-test    prove the check fails on made-up oversize code
"""

import argparse
import os
import re
import sys
import tempfile

MAX_FILE_LINES = 600
MAX_FUNCTION_LINES = 120
SOURCE_DIRS = ("src", "include", "apps")
SOURCE_EXTENSIONS = (".cpp", ".hpp", ".h", ".inl")

# ---- allow-list ------------------------------------------------------------------------------
# Tables: files or functions that are mostly numeric data or GLSL / string literals. Each entry
# says why it may be long. Paths are relative to the repository root; a function entry is
# (path, name) with the name as this script prints it.
TABLE_FILES = set()  # (none today)
TABLE_FUNCTIONS = {
    # The GPU shading compute shader: one GLSL raw string with a few #defines in front.
    ("src/gl/gpu_shade_shaders.cpp", "shading_shader_source"),
}

# owned by other branches, to split after merge
# Temporary entries for files that other engineers are changing now (issue 19): remove each
# entry once its file or function has been split.
OWNED_BY_OTHER_BRANCHES_FILES = set()
OWNED_BY_OTHER_BRANCHES_FUNCTIONS = set()


def _blank(text, start, end):
    """The text between start and end with everything but newlines replaced by spaces."""
    return "".join(c if c == "\n" else " " for c in text[start:end])


def strip_code(text):
    """The source with comments, literals and preprocessor lines blanked (line numbers kept)."""
    out = []
    i = 0
    n = len(text)
    at_line_start = True
    while i < n:
        c = text[i]
        if at_line_start and c == "#":
            # A preprocessor directive, with its backslash continuations.
            j = i
            while j < n:
                if text[j] == "\n" and text[j - 1] != "\\":
                    break
                j += 1
            out.append(_blank(text, i, j))
            i = j
            continue
        if c == "\n":
            at_line_start = True
            out.append(c)
            i += 1
            continue
        if not c.isspace():
            at_line_start = False
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            out.append(_blank(text, i, j))
            i = j
            continue
        if text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append(_blank(text, i, j))
            i = j
            continue
        raw = re.match(r'(?:u8|u|U|L)?R"([^()\\\s]{0,16})\(', text[i:i + 24])
        if raw and (i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_")):
            close = ")" + raw.group(1) + '"'
            j = text.find(close, i + raw.end())
            j = n if j < 0 else j + len(close)
            out.append(_blank(text, i, j))
            i = j
            continue
        if c == '"' or (c == "'" and not (i > 0 and text[i - 1].isalnum() and i + 1 < n
                                           and text[i + 1].isalnum())):
            # A string or character literal (a ' between digits is a digit separator).
            j = i + 1
            while j < n and text[j] != c and text[j] != "\n":
                j += 2 if text[j] == "\\" else 1
            j = min(j + 1, n)
            out.append(_blank(text, i, j))
            i = j
            continue
        out.append(c)
        i += 1
    return "".join(out)


_QUALIFIERS = re.compile(
    r"^(?:\s|\bconst\b|\bvolatile\b|\bnoexcept\b|\boverride\b|\bfinal\b|\bmutable\b|\btry\b|&|"
    r"->[\w\s:<>,*&\[\]]*)*$")
_NAME_BEFORE_PAREN = re.compile(r"((?:[\w~]+\s*::\s*)*(?:operator\s*[^\s(]+|[~\w]+))\s*$")


def _function_name(header):
    """The function's name in a header ending with `(...)` and qualifiers, and its offset."""
    close = header.rfind(")")
    depth = 0
    for k in range(close, -1, -1):
        if header[k] == ")":
            depth += 1
        elif header[k] == "(":
            depth -= 1
            if depth == 0:
                m = _NAME_BEFORE_PAREN.search(header[:k])
                if m:
                    return re.sub(r"\s+", "", m.group(1)), m.start(1)
                return "(lambda)", k
    return "?", 0


def classify(header):
    """'namespace', 'class', 'function' or 'other' for the block a header opens."""
    h = header.strip()
    if re.match(r"^(?:inline\s+)?namespace\b", h) or re.match(r"^extern\b\s*$", h):
        return "namespace"
    close = h.rfind(")")
    if close >= 0 and _QUALIFIERS.match(h[close + 1:]):
        return "function"
    if re.search(r"\b(?:class|struct|union|enum)\b", h) and "=" not in h and "(" not in h:
        return "class"
    return "other"


def scan_functions(text):
    """(name, first line, line count) for every namespace- or class-level function body."""
    code = strip_code(text)
    line_of = [0] * (len(code) + 1)
    line = 1
    for k, c in enumerate(code):
        line_of[k] = line
        if c == "\n":
            line += 1
    line_of[len(code)] = line

    functions = []
    stack = []  # (kind, name, name offset) per open brace
    header_start = 0
    for k, c in enumerate(code):
        if c in ";":
            if all(kind in ("namespace", "class") for kind, _, _ in stack):
                header_start = k + 1
        elif c == "{":
            if all(kind in ("namespace", "class") for kind, _, _ in stack):
                header = code[header_start:k]
                kind = classify(header)
                name, offset = ("", k)
                if kind == "function":
                    name, rel = _function_name(header)
                    offset = header_start + rel
                stack.append((kind, name, offset))
                header_start = k + 1
            else:
                stack.append(("inner", "", k))
        elif c == "}":
            if not stack:
                continue
            kind, name, offset = stack.pop()
            if kind == "function":
                first = line_of[offset]
                functions.append((name, first, line_of[k] - first + 1))
            if all(kind in ("namespace", "class") for kind, _, _ in stack):
                header_start = k + 1
    return functions


def source_files(root):
    for top in SOURCE_DIRS:
        for dirpath, dirnames, filenames in os.walk(os.path.join(root, top)):
            dirnames.sort()
            for f in sorted(filenames):
                if f.endswith(SOURCE_EXTENSIONS):
                    path = os.path.join(dirpath, f)
                    yield os.path.relpath(path, root).replace(os.sep, "/"), path


def check(root, allow_files=None, allow_functions=None):
    """The offenders' lines for the tree at root."""
    if allow_files is None:
        allow_files = set(TABLE_FILES) | set(OWNED_BY_OTHER_BRANCHES_FILES)
    if allow_functions is None:
        allow_functions = set(TABLE_FUNCTIONS) | set(OWNED_BY_OTHER_BRANCHES_FUNCTIONS)
    problems = []
    for rel, path in source_files(root):
        if rel in allow_files:
            continue
        with open(path, encoding="utf-8", errors="replace") as f:
            text = f.read()
        lines = text.count("\n") + (0 if text.endswith("\n") or not text else 1)
        if lines > MAX_FILE_LINES:
            problems.append(f"{rel}:1: file is {lines} lines (max {MAX_FILE_LINES})")
        for name, first, count in scan_functions(text):
            if count > MAX_FUNCTION_LINES and (rel, name) not in allow_functions:
                problems.append(
                    f"{rel}:{first}: function {name} is {count} lines (max {MAX_FUNCTION_LINES})")
    return problems


def self_test():
    """The check must fail on an oversize function and file, and pass on small ones."""
    body = "".join(f"    total += {i};\n" for i in range(125))
    big_function = ("namespace demo {\nint too_long(int x) const noexcept {\n    int total = x;\n"
                    + body + "    return total;\n}\n}  // namespace demo\n")
    small = ('struct S {\n  int f() const { return 1; }\n};\n'
             'static const char* kGlsl = R"(void main() { { { } } })";\n'
             "int ok(int a) {\n  return a + 1'000;  // }\n}\n")
    table = "".join(f"const float k{i} = {i}.0f;\n" for i in range(MAX_FILE_LINES + 5))
    failures = []
    with tempfile.TemporaryDirectory() as root:
        os.makedirs(os.path.join(root, "src", "lib"))
        for name, text in (("big.cpp", big_function), ("small.cpp", small), ("table.cpp", table)):
            with open(os.path.join(root, "src", "lib", name), "w") as f:
                f.write(text)
        problems = check(root, set(), set())
        expected = [
            "src/lib/big.cpp:2: function too_long is 129 lines (max 120)",
            f"src/lib/table.cpp:1: file is {MAX_FILE_LINES + 5} lines (max {MAX_FILE_LINES})",
        ]
        if problems != expected:
            failures.append(f"expected {expected}, got {problems}")
        names = [f[0] for f in scan_functions(small)]
        if names != ["f", "ok"]:
            failures.append(f"expected functions ['f', 'ok'] in the small file, got {names}")
        if check(root, {"src/lib/table.cpp"}, {("src/lib/big.cpp", "too_long")}):
            failures.append("the allow-list did not silence the offenders")
    for f in failures:
        print(f"self-test: {f}", file=sys.stderr)
    if not failures:
        print("self-test: the check fails on an oversize function and file, as it should")
    return 1 if failures else 0


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--root", default=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    parser.add_argument("--self-test", action="store_true")
    parser.add_argument("--no-allow-list", action="store_true")
    args = parser.parse_args()
    if args.self_test:
        return self_test()
    problems = check(args.root, set(), set()) if args.no_allow_list else check(args.root)
    for p in problems:
        print(p)
    if problems:
        print(f"{len(problems)} structure problem(s): split the file or function "
              f"(scripts/check_structure.py)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
