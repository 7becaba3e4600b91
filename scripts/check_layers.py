#!/usr/bin/env python3
"""Checks that the includes, the CMake links and ARCHITECTURE.md agree.

ARCHITECTURE.md's layer table is the source of truth: its rows, top to
bottom, are the layer order, and its "uses" column lists what each built
module links. The check fails (exit status 1, one line per problem, naming
file:line, the offending include or link and the rule) when

  (a) a file under src/traverse/M/ (production or _test.cc) includes
      "traverse/X/..." for a module X below M in the table. Unit tests, like
      the production code, may use the modules above their module (odometry's
      tests make ground truth with sim). tests/, bench/ and fuzz/ may include
      any module;
  (b) the traverse_* DEPS of M's traverse_module() differ from the modules its
      production files include (a missing or an extra link), or a TEST_DEPS
      module is not above M;
  (c) the order of add_subdirectory() in src/traverse/CMakeLists.txt differs
      from the table's order of built modules, or a built module's "uses"
      (modules and external libraries) differs from its CMake DEPS.

Usage: scripts/check_layers.py [SOURCE_DIR]   (default: this script's repository)
Python 3 standard library only.
"""

import pathlib
import re
import sys

INCLUDE_RE = re.compile(r'^\s*#\s*include\s*"traverse/([^/"]+)/[^"]*"')
SOURCE_SUFFIXES = {".h", ".hpp", ".cc", ".cpp"}
# Top-level folders whose files may include any module (they sit above app).
FREE_DIRS = ("tests", "bench", "fuzz")

# The names of external libraries in the "uses" column -> their CMake targets.
EXTERNAL_TARGETS = {
    "Eigen": "Eigen3::Eigen",
    "fmt": "fmt::fmt",
    "spdlog": "spdlog::spdlog",
    "nlohmann-json": "nlohmann_json::nlohmann_json",
    "CLI11": "CLI11::CLI11",
    "GDAL": "GDAL::GDAL",
    "libpng": "PNG::PNG",
    "Threads": "Threads::Threads",
}


class Problems:
    def __init__(self, root):
        self.root = root
        self.lines = []

    def add(self, path, line, message):
        rel = path.relative_to(self.root) if path.is_absolute() else path
        self.lines.append(f"{rel}:{line}: {message}" if line else f"{rel}: {message}")


def read_layer_table(path, problems):
    """[(module, status, uses, line)] of the table whose header starts with '| module |'."""
    rows = []
    in_table = False
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if line.startswith("| module |"):
            in_table = True
            continue
        if not in_table:
            continue
        if line.startswith("|---"):
            continue
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        m = re.fullmatch(r"`(\w+)`", cells[0])
        if not m or len(cells) < 4:
            problems.add(path, n, "layer table row is not '| `module` | status | holds | uses |'")
            continue
        rows.append((m.group(1), cells[1], cells[-1], n))
    if not rows:
        problems.add(path, 0, "no layer table (a header line starting with '| module |')")
    return rows


def parse_uses(text, modules):
    """The "uses" cell as a set of traverse_* and external CMake targets, plus unknown names."""
    targets, unknown = set(), []
    # Items separated by ',' or ';' outside parentheses: "OpenCV (core, imgproc)" is one item.
    for item in re.findall(r"[^,;()]+(?:\([^)]*\))?", text):
        item = item.strip()
        if not item:
            continue
        m = re.fullmatch(r"([\w+-]+)\s*(?:\(([^)]*)\))?", item)
        if not m:
            unknown.append(item)
            continue
        name, components = m.group(1), m.group(2)
        if name in modules and components is None:
            targets.add("traverse_" + name)
        elif name == "OpenCV" and components:
            targets.update("opencv_" + c.strip() for c in components.split(",") if c.strip())
        elif name in EXTERNAL_TARGETS and components is None:
            targets.add(EXTERNAL_TARGETS[name])
        else:
            unknown.append(item)
    return targets, unknown


def parse_module_cmake(path):
    """{keyword: [(token, line)]} of the traverse_module() call in `path`, or None."""
    text = path.read_text(encoding="utf-8")
    start = text.find("traverse_module(")
    if start < 0:
        return None
    out = {"SRCS": [], "DEPS": [], "TESTS": [], "TEST_DEPS": [], "_line": text.count("\n", 0, start) + 1}
    keyword = None
    depth = 0
    line = out["_line"]
    body = text[start + len("traverse_module("):]
    for raw in body.splitlines(keepends=True):
        code = raw.split("#", 1)[0]
        done = False
        for token in re.findall(r"[()]|[^\s()]+", code):
            if token == "(":
                depth += 1
            elif token == ")":
                if depth == 0:
                    done = True
                    break
                depth -= 1
            elif token in out and token != "_line":
                keyword = token
            elif keyword is not None:
                out[keyword].append((token, line))
            # the first token is the module name
        line += raw.count("\n")
        if done:
            break
    return out


def subdirectory_order(path):
    order = []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        m = re.match(r"\s*add_subdirectory\((\w+)\)", line.split("#", 1)[0])
        if m:
            order.append((m.group(1), n))
    return order


def includes_of(path):
    """[(module, line number, include text)] of a source file."""
    out = []
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        text = path.read_text(encoding="latin-1")
    for n, line in enumerate(text.splitlines(), start=1):
        m = INCLUDE_RE.match(line)
        if m:
            out.append((m.group(1), n, line.strip()))
    return out


def source_files(folder):
    return sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix in SOURCE_SUFFIXES)


def main(argv):
    root = pathlib.Path(argv[1]).resolve() if len(argv) > 1 else pathlib.Path(__file__).resolve().parent.parent
    problems = Problems(root)
    arch = root / "ARCHITECTURE.md"
    modules_dir = root / "src" / "traverse"

    rows = read_layer_table(arch, problems)
    layer = {name: i for i, (name, _, _, _) in enumerate(rows)}
    row_of = {name: (status, uses, line) for name, status, uses, line in rows}
    built = [p.name for p in sorted(modules_dir.iterdir()) if (p / "CMakeLists.txt").is_file()]

    def above(m):
        return [x for x, _, _, _ in rows if layer[x] < layer[m]]

    for m in built:
        if m not in layer:
            problems.add(arch, 0, f"module '{m}' (src/traverse/{m}/) has no row in the layer table")
        elif row_of[m][0] == "planned":
            problems.add(arch, row_of[m][2], f"module '{m}' is built (src/traverse/{m}/) but its status is 'planned'")
    for name, status, _, line in rows:
        if status != "planned" and name not in built:
            problems.add(arch, line, f"module '{name}' has status '{status}' but no src/traverse/{name}/CMakeLists.txt")

    # (a) includes against the layer order.
    num_files = num_includes = 0
    prod_includes = {m: {} for m in built}  # module -> {included module: first (file, line)}
    scanned = [(f, "src") for f in source_files(root / "src")]
    for d in FREE_DIRS:
        if (root / d).is_dir():
            scanned += [(f, d) for f in source_files(root / d)]
    for f, top in scanned:
        num_files += 1
        rel = f.relative_to(root)
        owner = None
        if top == "src":
            parts = rel.parts
            if len(parts) < 4 or parts[1] != "traverse" or parts[2] not in layer:
                problems.add(f, 0, "a source file outside every module of the layer table (src/traverse/<module>/)")
                continue
            owner = parts[2]
        is_test = f.stem.endswith("_test")
        for x, n, text in includes_of(f):
            num_includes += 1
            if x not in layer:
                problems.add(f, n, f"{text}: '{x}' is not a module of ARCHITECTURE.md's layer table")
                continue
            if not (modules_dir / x).is_dir():
                problems.add(f, n, f"{text}: module '{x}' is planned, not built")
                continue
            if owner is None:
                continue  # tests/, bench/, fuzz/: anything
            if x != owner and layer[x] > layer[owner]:
                kind = "unit tests" if is_test else "production code"
                allowed = ", ".join(above(owner)) or "no other module"
                problems.add(f, n, f"{text}: {owner} ({kind}) includes {x}, which is below it in ARCHITECTURE.md's "
                                   f"layer table; {owner} may use only the modules above it: {allowed}")
            if not is_test and x != owner and owner in prod_includes:
                prod_includes[owner].setdefault(x, (f, n))

    # (b) CMake DEPS = what the production files include; TEST_DEPS above the module.
    cmake_deps = {}
    for m in built:
        cmake = modules_dir / m / "CMakeLists.txt"
        decl = parse_module_cmake(cmake)
        if decl is None:
            problems.add(cmake, 0, f"no traverse_module({m} ...) call")
            continue
        deps = {}
        for token, line in decl["DEPS"]:
            deps.setdefault(token, line)
        cmake_deps[m] = set(deps)
        linked = {t[len("traverse_"):]: line for t, line in deps.items() if t.startswith("traverse_")}
        for x, line in sorted(linked.items()):
            if x not in prod_includes[m]:
                problems.add(cmake, line, f"traverse_{m} links traverse_{x}, but no production file of {m} includes "
                                          f"\"traverse/{x}/...\" (the links are exactly the modules it includes)")
            elif m in layer and x in layer and layer[x] >= layer[m]:
                problems.add(cmake, line, f"traverse_{m} links traverse_{x}, which is not above {m} in the layer table")
        for x, (f, n) in sorted(prod_includes[m].items()):
            if x not in linked:
                problems.add(cmake, decl["_line"],
                             f"DEPS of traverse_{m} lack traverse_{x}, which {f.relative_to(root)}:{n} includes")
        for token, line in decl["TEST_DEPS"]:
            if token.startswith("traverse_"):
                x = token[len("traverse_"):]
                if x not in layer or m not in layer or layer[x] >= layer[m]:
                    problems.add(cmake, line, f"TEST_DEPS of traverse_{m} name {token}, which is not above {m} in "
                                              f"the layer table (unit tests may use only the modules above theirs)")

    # (c) the table against CMake: subdirectory order and "uses".
    top_cmake = modules_dir / "CMakeLists.txt"
    order = [(m, n) for m, n in subdirectory_order(top_cmake)]
    table_order = [name for name, _, _, _ in rows if name in built]
    if [m for m, _ in order] != table_order:
        first = next((i for i, (a, b) in enumerate(zip([m for m, _ in order], table_order)) if a != b),
                     min(len(order), len(table_order)))
        line = order[first][1] if first < len(order) else 0
        problems.add(top_cmake, line, "add_subdirectory order " + ", ".join(m for m, _ in order) +
                     " differs from ARCHITECTURE.md's layer table: " + ", ".join(table_order))
    module_names = set(layer)
    for m in built:
        if m not in row_of or m not in cmake_deps:
            continue
        _, uses, line = row_of[m]
        listed, unknown = parse_uses(uses, module_names)
        for u in unknown:
            problems.add(arch, line, f"'uses' of {m}: unknown name '{u}' (a module, OpenCV (components), or one of "
                                     + ", ".join(sorted(EXTERNAL_TARGETS)) + ")")
        missing = sorted(cmake_deps[m] - listed)
        extra = sorted(listed - cmake_deps[m])
        if missing or extra:
            what = []
            if missing:
                what.append("lacks " + ", ".join(missing))
            if extra:
                what.append("lists " + ", ".join(extra) + " which CMake does not link")
            problems.add(arch, line, f"'uses' of {m} disagrees with DEPS in src/traverse/{m}/CMakeLists.txt: "
                                     + "; ".join(what))

    if problems.lines:
        for p in problems.lines:
            print(p)
        print(f"check_layers: {len(problems.lines)} problem(s); the layer order and the 'uses' column are "
              f"ARCHITECTURE.md's layer table", file=sys.stderr)
        return 1
    print(f"check_layers: OK ({len(built)} modules, {num_files} files, {num_includes} traverse includes)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
