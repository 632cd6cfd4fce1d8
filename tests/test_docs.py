"""The README and the docs/ pages: every relative link resolves (a file, and a heading where it
names one), the README stays a short front door, the examples of --help and of the pages agree,
every flag a page names is one of the command it goes with, every module architecture.md names is
in the tree and its layers are the package's imports, and usage.md's evaluation seeds are a run's."""

from lab import cli, evaluation

import ast
import functools
import importlib
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from helpers import folder_of, read_json, run_in_process

import common
import reinforce
import sweep

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)|<img src=\"([^\"]+)\"")


def slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
    return {slug(line.lstrip("#")) for line in text.splitlines() if line.startswith("#")}


def broken_links(page: Path) -> list[str]:
    broken = []
    for match in LINK.finditer(page.read_text()):
        target = match.group(1) or match.group(2)
        if re.match(r"[a-z]+:", target):  # https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        resolved = (page.parent / path).resolve() if path else page
        if not resolved.exists() or (anchor and resolved.suffix == ".md" and anchor not in anchors(resolved)):
            broken.append(target)
    return broken


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_relative_link_resolves(page):
    assert broken_links(page) == []


def test_the_readme_is_a_short_front_door():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 250
    assert "## Quick start" in lines[:60]
    assert len(list((ROOT / "docs").glob("*.md"))) >= 3


def test_the_sweep_examples_of_the_help_are_the_usage_pages():
    examples = [line.strip() for line in sweep.__doc__.splitlines() if line.strip().startswith("python ")]
    usage = (ROOT / "docs" / "usage.md").read_text()
    assert examples and all(example in usage for example in examples)


# --------------------------------------------------------------------------------------------------
# Every flag a page names is a flag of the command it goes with
# --------------------------------------------------------------------------------------------------
EXTERNAL = ("ray", "tensorboard", "git", "pip", "pytest", "venv")  # commands that are not the project's
REFUSED = {"--total-step": "a2c"}  # named as a bad flag (reliability.md): the command must refuse it
COMMAND = re.compile(r"""
    (?:[\w./]*/)?python3?\s+(?:-m\s+(?P<module>[\w.]+)|(?P<run>[\w/]+\.py))  # python x.py, python -m x
    | (?<![\w/.-])(?P<script>[a-z0-9_]+\.py)\b                                # x.py
    | \b(?P<external>ray|tensorboard|git|pip|cleanrl/\w+\.py)\s+(?=-|[a-z])   # another program (a peer's)
""", re.X)
FLAG = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")


@functools.cache
def accepted(module: str) -> frozenset[str]:
    """The flags of ``python <module>.py`` or ``python -m <module>``: those of the parser its
    ``parser()`` or ``build_parser()`` makes, or, for a command that builds its parser in ``main``,
    the flags its source adds (read, not run: such a main goes on to do its work)."""
    if module.startswith("new:"):  # a script the page makes: build_parser's shared flags
        parser = cli.build_parser(module[4:], "")
        return frozenset(o for action in parser._actions for o in action.option_strings)
    tree = ast.parse((ROOT / f"{module.replace('.', '/')}.py").read_text())
    defined = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    factories = defined & {"parser", "build_parser"}
    if factories:
        parser = getattr(importlib.import_module(module), factories.pop())()
        return frozenset(o for action in parser._actions for o in action.option_strings)
    calls = [node for node in ast.walk(tree) if isinstance(node, ast.Call)]
    own = frozenset(arg.value for node in calls if getattr(node.func, "attr", None) == "add_argument"
                    for arg in node.args if isinstance(arg, ast.Constant) and str(arg.value).startswith("--"))
    # a benchmark's parser starts from benchmarks.printed's, which adds --doc
    shared = any(getattr(node.func, "id", None) == "printed_parser" for node in calls)
    return own | (accepted("benchmarks.printed") if shared else frozenset())


@functools.cache
def scripts() -> tuple[str, ...]:
    from lab.scripts import algorithm_scripts

    return algorithm_scripts(ROOT)


def flags_of(module: str, words: str) -> frozenset[str]:
    """The flags a command takes: sweep.py's and those of the script it sweeps (every script's when
    the words do not name one)."""
    if module != "sweep":
        return accepted(module)
    swept = [w for w in words.split() if w in scripts()]
    return accepted("sweep").union(*(accepted(s) for s in (swept[:1] or scripts())))


@functools.cache
def is_command(name: str) -> bool:
    """Whether the project's module ``name`` (dotted) is a command: it has a parser or a main."""
    path = ROOT / f"{name.replace('.', '/')}.py"
    return path.exists() and bool(re.search(r"^def (main|parser|build_parser)\(", path.read_text(), re.M))


def commands_in(text: str) -> list[tuple[int, str | None]]:
    """Where ``text`` names a command, and which: the project's module (``new:<name>`` for ``python
    <name>.py`` of a script the page makes, as extending.md does), or None for another program."""
    found = []
    for m in COMMAND.finditer(text):
        module = m.group("module") or ""
        if m.group("external") or module.split(".")[0] in EXTERNAL:
            found.append((m.start(), None))
            continue
        name = (module or m.group("run") or m.group("script")).removesuffix(".py").replace("/", ".")
        if is_command(name):
            found.append((m.start(), name))
        elif m.group("run") and "." not in name:
            found.append((m.start(), f"new:{name}"))
    return found


def sections(page: Path) -> list[list[tuple[bool, str]]]:
    """The page cut at its headings: each section's pieces, code blocks (True) and prose (False)."""
    out: list[list[tuple[bool, str]]] = [[]]
    for i, block in enumerate(re.split(r"^```.*$", page.read_text(), flags=re.M)):
        if i % 2:
            out[-1].append((True, block))
            continue
        for j, piece in enumerate(re.split(r"^(?=#{1,6} )", block, flags=re.M)):
            if j:
                out.append([])
            out[-1].append((False, piece))
    return out


def named_flags(page: Path) -> list[tuple[str, frozenset[str] | None, str]]:
    """Each flag the page names: the flag, the flags of the command it goes with (None: another
    program's) and where it stands. A flag on a command line (a line of a code block, or a code
    span that names a command) goes with that command alone. A flag in prose goes with the
    commands its section names, or with the algorithm scripts, whose flags the runs are made with
    (prose names those beside other commands: "the seeds of `--runs`, the settings of a sweep, the
    methods of `reproduce.py`")."""
    out = []
    for section in sections(page):
        names = {name for _, text in section for _, name in commands_in(text) if name}
        prose = frozenset().union(*(flags_of(name, "") for name in [*names, *scripts()]))
        for code, text in section:
            if code:  # command lines
                for line in text.splitlines():
                    for part in re.split(r"&&|;|\|", line.split("  #")[0]):
                        commands, flags = commands_in(part), FLAG.findall(part)
                        assert commands or not flags, f"{page.name}: flags without a command: {line!r}"
                        start, name = commands[0] if commands else (0, None)
                        out += [(flag, None if name is None else flags_of(name, part[start:]), line)
                                for flag in flags]
                continue
            for span in re.findall(r"`([^`]+)`", text):
                commands = commands_in(f" {span}")
                if commands:  # a command line in the prose
                    name = commands[0][1]
                    out += [(flag, None if name is None else flags_of(name, span), span)
                            for flag in FLAG.findall(span)]
                    text = text.replace(f"`{span}`", " ", 1)
            out += [(flag.group(), prose, " ".join(text[max(0, flag.start() - 60):flag.end() + 20].split()))
                    for flag in FLAG.finditer(text)]
    return out


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_flag_a_page_names_is_a_flag_of_its_command(page):
    unknown = []
    for flag, allowed, where in named_flags(page):
        if allowed is None:  # another program's (ray, tensorboard, git, pip)
            continue
        if flag in REFUSED:
            assert flag not in accepted(REFUSED[flag]), f"{flag} is named as a bad flag, but is one"
            continue
        if flag not in allowed:
            unknown.append((flag, where))
    assert unknown == []


# --------------------------------------------------------------------------------------------------
# Every module docs/architecture.md names is in the tree, and its layers are the package's
# --------------------------------------------------------------------------------------------------
ARCHITECTURE = ROOT / "docs" / "architecture.md"


def resolves(name: str) -> bool:
    """Whether the dotted ``lab...`` name is a module of the tree or an attribute of one."""
    parts = name.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            found = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError:
            continue
        for attribute in parts[cut:]:
            if not hasattr(found, attribute):
                return False
            found = getattr(found, attribute)
        return True
    return False


def test_every_module_the_architecture_page_names_is_in_the_tree():
    text = ARCHITECTURE.read_text()
    names = {re.sub(r"\(.*", "", span) for span in re.findall(r"`(lab\.[\w.]+(?:\(\))?)", text)}
    assert len(names) > 20 and [n for n in sorted(names) if not resolves(n)] == []
    files = set(re.findall(r"`([\w/]+\.py)`", text))
    assert [f for f in sorted(files) if not (ROOT / f).exists()] == []
    listed = set(re.findall(r"`(\w+)\.py`", text[:text.index("`common.py`")]))  # the first sentence's scripts
    assert listed == set(scripts()), "the page's list of algorithm scripts is not lab.scripts'"


def layers() -> list[list[str]]:
    """The page's layers of ``lab``, top first: the parts each numbered line names (before its
    parenthesis)."""
    text = ARCHITECTURE.read_text()
    rule = text[text.index("## The dependency rule"):text.index("## Where a new algorithm")]
    return [re.findall(r"`(\w+)`", line.split("(")[0]) for line in re.findall(r"^ +\d+\. (.*)$", rule, re.M)]


def lab_imports(path: Path) -> set[str]:
    """The parts of ``lab`` (its top-level modules and subpackages) that the module at ``path``
    imports, and the top-level modules outside it that it imports."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            module = node.module.split(".")
            if module == ["lab"]:
                found |= {alias.name for alias in node.names}
            else:
                found.add(module[1] if module[0] == "lab" else f"top:{module[0]}")
        elif isinstance(node, ast.Import):
            for alias in node.names:
                module = alias.name.split(".")
                found.add(module[1] if module[0] == "lab" and len(module) > 1 else f"top:{module[0]}")
    return found


def test_the_architecture_pages_layers_are_the_package_and_its_imports_follow_them():
    """Every part of lab is in one layer (or is analysis), each imports only the layers below its
    own, analysis only what the page says it uses, and no part imports common or a script."""
    order = {part: i for i, line in enumerate(layers()) for part in line}
    assert sum(map(len, layers())) == len(order), "a part is in two layers"
    package = ROOT / "lab"
    parts = {p.stem for p in package.glob("*.py") if p.stem != "__init__"}
    parts |= {p.name for p in package.iterdir() if (p / "__init__.py").exists()}
    assert set(order) | {"analysis"} == parts
    text = ARCHITECTURE.read_text()
    sentence = re.split(r"\.\s", text[text.index("`analysis` stands apart"):])[0]
    analysis_uses = set(re.findall(r"`(\w+)`", sentence)) & parts - {"analysis"}
    top_level = {p.stem for p in ROOT.glob("*.py")}
    wrong = []
    for path in sorted(package.rglob("*.py")):
        part = path.relative_to(package).parts[0].removesuffix(".py")
        if part == "__init__":
            continue
        for used in lab_imports(path) - {part}:
            if used.startswith("top:"):
                if used[4:] in top_level:
                    wrong.append((path.name, used[4:]))
            elif part == "analysis" and used not in analysis_uses:
                wrong.append((path.name, used))
            elif part != "analysis" and not order[used] > order[part]:
                wrong.append((path.name, used))
    assert wrong == []


# --------------------------------------------------------------------------------------------------
# docs/usage.md's evaluation seeds are the run's
# --------------------------------------------------------------------------------------------------
def test_following_the_usage_pages_seed_formula_gives_the_runs_evaluation_episodes(tmp_path, monkeypatch):
    """The page's expression for the seeds of evaluation i of the run with seed s, evaluated as it is
    written: it gives the seeds of every evaluation the run played (the periodic ones and the final
    one), and the final one's episodes, played from the run's model with those seeds, give the
    final evaluation the run recorded."""
    usage = " ".join((ROOT / "docs" / "usage.md").read_text().split())
    formula = re.search(r"Episode j of evaluation i of the run with seed s starts from "
                        r"`env.reset\(seed=...\)`, with the j-th word of `([^`]+)`", usage).group(1)

    def page_seeds(s: int, i: int, n: int) -> list[int]:
        names = {"SeedSequence": np.random.SeedSequence, "s": s, "i": i, "n": n}
        return [int(x) for x in eval(formula, names)]

    played, play = [], evaluation.Evaluator.play
    monkeypatch.setattr(evaluation.Evaluator, "play",
                        lambda self, act, seeds: played.extend(seeds) or play(self, act, seeds))
    flags = ["--runs", "2", "--seed", "7", "--total-steps", "1500", "--hidden-size", "16", "--eval-every",
             "500", "--eval-episodes", "3", "--final-eval-episodes", "5", "--workers", "1", "--quiet"]
    assert run_in_process(reinforce, *flags, "--results-dir", str(tmp_path)) == 0
    runs = folder_of(reinforce, tmp_path, *flags)
    expected = []
    for s in (7, 8):
        periodic = (runs / f"seed_{s}.eval.csv").read_text().count("\n") - 2
        assert periodic >= 2  # a header, the periodic evaluations, the final one
        expected += [page_seeds(s, i, 3) for i in range(1, periodic + 1)] + [page_seeds(s, 0, 5)]
    assert sorted(played) == sorted(expected)

    model = torch.load(runs / "seed_8.pt", weights_only=True)
    net = common.StackedMLP.from_linear_states([model["networks"][model["actor"]]])
    env, returns = gym.make("CartPole-v1"), []
    for seed in page_seeds(8, 0, 5):
        obs, _ = env.reset(seed=seed)
        done, total = False, 0.0
        while not done:
            action = int(net.outputs(np.asarray(obs, dtype=np.float32)[None])[0].argmax())
            obs, reward, terminated, truncated, _ = env.step(action)
            total, done = total + reward, terminated or truncated
        returns.append(total)
    final = read_json(runs / "seed_8.json")["final_evaluation"]
    assert final["episodes"] == 5 and final["mean_return"] == np.mean(returns) and np.std(returns) > 0


# --------------------------------------------------------------------------------------------------
# The pages' counts of scripts, methods and a figure's curves are the tree's
# --------------------------------------------------------------------------------------------------
NUMBERS = {word: n for n, word in enumerate("zero one two three four five six seven eight nine ten".split())}
COUNTED = re.compile(r"\bthe (\w+) (scripts|policy-gradient (?:algorithms|methods)|DQN variants)\b", re.I)
FIGURE = re.compile(r"!\[([^\]]*)\]\(([^)\s]+\.png)\)")


def stated(word: str) -> int | None:
    """The number a word states (``seven``, ``20``), if it states one."""
    return int(word) if word.isdigit() else NUMBERS.get(word.lower())


def test_the_pages_counts_of_scripts_and_of_a_figures_curves_are_the_trees():
    """Every count a page states of the tree: "the seven scripts" (the algorithm scripts, found as
    sweep.py finds them), "the six policy-gradient methods" and "the four DQN variants" (the
    catalogue's), and of a figure, "the six policy-gradient algorithms, mean over 20 runs": the
    folders of runs of that kind in the figure's environment, each with that many runs."""
    from lab.analysis.catalogue import ALGORITHMS, DQN_VARIANTS
    from lab.analysis.loading import folder_identity
    from lab.scripts import algorithm_scripts

    kinds = {"scripts": len(algorithm_scripts(ROOT)), "DQN variants": len(DQN_VARIANTS),
             "policy-gradient": sum(not m.dqn for m in ALGORITHMS.values())}
    wrong, figures = [], 0
    for page in PAGES:
        text = " ".join(page.read_text().split())
        for found in COUNTED.finditer(text):
            kind = found[2] if found[2] in kinds else "policy-gradient"
            if stated(found[1]) is not None and stated(found[1]) != kinds[kind]:
                wrong.append((page.name, found[0], kinds[kind]))
        for alt, link in FIGURE.findall(text):
            said = COUNTED.search(alt)
            if said is None:
                continue
            figures += 1
            root = (page.parent / link).resolve().parent.parent  # results/<env-id>
            dqn = "DQN" in said[2]
            held = [p for p in root.iterdir() if p.is_dir() and any(p.glob("seed_*.json"))
                    and (folder_identity(p).method in DQN_VARIANTS) == dqn]
            if stated(said[1]) != len(held):
                wrong.append((page.name, alt, f"{len(held)} folders"))
            runs = re.search(r"mean over (\d+) runs", alt)
            for folder in held if runs else []:
                if len(list(folder.glob("seed_*.json"))) != int(runs[1]):
                    wrong.append((page.name, alt, folder.name))
    assert wrong == [] and figures >= 5


def test_the_engines_share_of_a2c_and_ppo_on_reacher_is_what_speed_md_says():
    """docs/speed.md's breakdown on Reacher-v5 (benchmarks.breakdown): for A2C and for PPO the
    environments' step and reset (MuJoCo's physics and gymnasium's around it) is the largest part,
    the engine's own share (its part of collecting, the checks and rows, the rest) is under half,
    and PPO's update (GAE to Adam) takes a larger share than A2C's (losses to Adam)."""
    page = (ROOT / "docs" / "speed.md").read_text()
    block = page.split("<!-- breakdown-Reacher-v5-5:start -->")[1].split("<!-- breakdown-Reacher-v5-5:end")[0]
    tables = {}
    for part in re.split(r"\n(?=(?:a2c|ppo) on Reacher-v5)", block)[1:]:
        rows = re.findall(r"^\| (.+?) \| [\d.]+ \| (\d+)% \|", part, re.M)
        tables[part.split()[0]] = {name: int(share) for name, share in rows}
    assert set(tables) == {"a2c", "ppo"}
    engine_rows = ("collecting: the engine's", "checks and rows", "the rest")
    for name, shares in tables.items():
        assert 98 <= sum(shares.values()) <= 102, name  # every phase, each share rounded
        environment = sum(v for k, v in shares.items() if "MuJoCo's physics" in k or "gymnasium's step" in k)
        engine = sum(v for k, v in shares.items() if k.startswith(engine_rows))
        update = sum(shares.values()) - environment - engine
        assert environment > max(engine, update) and engine < 50, (name, environment, engine, update)
        tables[name] = update
    assert tables["ppo"] > tables["a2c"]


def test_the_readme_says_where_mujocos_bits_were_verified():
    """The README's line on MuJoCo's arms names the checks and the CPU the committed files were made
    on: the fingerprint table's lines of each arm and the golden rows of A2C on Reacher, both of the
    AMD EPYC family its first line and made_on.txt name."""
    readme = " ".join((ROOT / "README.md").read_text().split())
    table = (ROOT / "tests" / "fingerprints.txt").read_text().splitlines()
    made_on = (ROOT / "tests" / "golden" / "made_on.txt").read_text()
    family = re.match(r"# AMD EPYC \(family (\d+), model \d+\)", table[0]).group(1)
    assert made_on.startswith(f"AMD EPYC (family {family},")
    for arm in ("Reacher-v5", "Pusher-v5"):
        assert any(line.startswith(f"env.{arm} pool") for line in table), arm
    assert (ROOT / "tests" / "golden" / "a2c_reacher.txt").is_file()
    assert ("MuJoCo's arms (its own C code) by their fingerprints (each arm's steps under fixed actions, "
            f"hashed) and golden rows (A2C on Reacher), made on family {family} only.") in readme
