"""The documentation site builds with no warning (mkdocs --strict), API pages and CLI reference included."""

import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_docs_build_strict(tmp_path):
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    res = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(tmp_path / "site")],
                         cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    cli = (tmp_path / "site" / "cli" / "index.html").read_text()
    assert "otil sweep" in cli and "--grid" in cli  # generated from the parser, not hand-written
    api = (tmp_path / "site" / "api" / "rewards" / "index.html").read_text()
    assert "make_rewarder" in api and "resolve_config" in api
    import glob
    import re

    pages = {p: open(p).read() for p in glob.glob(str(tmp_path / "site" / "**" / "*.html"), recursive=True)}
    raw = {p: m.group(0) for p, html in pages.items()
           if (m := re.search(r":(func|class|meth|mod|attr|data|exc|obj):`", html))}
    assert not raw, raw  # a reST role the Markdown renderer shows as text
    assert 'class="autorefs autorefs-internal"' in api  # `otil.x` names in docstrings are links
    concepts = (tmp_path / "site" / "concepts" / "index.html").read_text()
    assert concepts.count('class="arithmatex"') >= 8 and "$$" not in concepts  # equations go to MathJax
    assert "Eq. 5" in concepts and "\\mu^*" in concepts
    changelog = (tmp_path / "site" / "changelog" / "index.html").read_text()
    assert "Keep a Changelog" in changelog and "0.2.0" in changelog


def test_the_numpy_example_of_the_docs_runs():
    text = open(os.path.join(ROOT, "docs", "integrations.md")).read()
    code = text.split("```python\n", 1)[1].split("```", 1)[0]  # the first snippet: the rewarder on plain arrays
    scope: dict = {}
    exec(compile(code, "docs/integrations.md", "exec"), scope)
    assert scope["rewards"].shape == (100,) and len(scope["rewarder"].last_info["chosen"]) == 3


def test_the_sb3_demos_recipe_of_the_docs_runs(tmp_path, monkeypatch):
    from stable_baselines3 import PPO

    from otil.data import load_demos

    PPO("MlpPolicy", "Pendulum-v1", seed=0).save(tmp_path / "expert.zip")  # an untrained model stands in
    text = open(os.path.join(ROOT, "docs", "integrations.md")).read()
    code = text.split("### Demos from an SB3 expert", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "docs/integrations.md", "exec"), {})
    demos = load_demos(str(tmp_path / "pendulum.npz"), env_id="gym:Pendulum-v1")
    assert len(demos) == 10 and demos.observations[0].shape == (201, 3)


def test_the_tutorials_python_blocks_run_in_order(tmp_path, monkeypatch):
    text = open(os.path.join(ROOT, "docs", "tutorial.md")).read()
    blocks = [b.split("```", 1)[0] for b in text.split("```python\n")[1:]]
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    for block in blocks:
        exec(compile(block, "docs/tutorial.md", "exec"), scope)
    assert len(scope["demos"]) == 10 and scope["rewards"].shape == (200,)
    assert scope["demos"].returns.mean() > -400  # the toy controller swings the pendulum up


def _image_links() -> set[str]:
    """The local images that README.md and docs/**/*.md show, as paths relative to the repository."""
    import glob
    import re

    links = set()
    for md in [os.path.join(ROOT, "README.md"), *glob.glob(os.path.join(ROOT, "docs", "**", "*.md"), recursive=True)]:
        for link in re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", open(md).read()):
            if not link.startswith(("http://", "https://")):
                links.add(os.path.relpath(os.path.normpath(os.path.join(os.path.dirname(md), link)), ROOT))
    return links


def test_every_shipped_plot_is_shown_and_every_shown_plot_exists():
    """A PNG under docs/results that no page shows is a stale plot nobody redraws (issue 20); a link to a
    missing one is a hole in the page."""
    import glob

    shown = _image_links()
    missing = sorted(p for p in shown if not os.path.exists(os.path.join(ROOT, p)))
    assert not missing, f"pages show images that do not exist: {missing}"
    shipped = {os.path.relpath(p, ROOT) for p in glob.glob(os.path.join(ROOT, "docs", "results", "**", "*.png"), recursive=True)}
    orphans = sorted(shipped - shown)
    assert not orphans, f"PNGs under docs/results that no page shows: {orphans}"
