"""The generated parameter reference matches the code, and the README names the two commands first."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_parameters_doc_is_up_to_date():
    spec = importlib.util.spec_from_file_location('gen_param_docs', ROOT / 'tools' / 'gen_param_docs.py')
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert (ROOT / 'docs' / 'parameters.md').read_text() == mod.render(), \
        'docs/parameters.md is stale: run `tools/in_env python tools/gen_param_docs.py`'


def test_readme_starts_with_the_two_commands_and_ci_runs_the_test_one():
    readme = (ROOT / 'README.md').read_text()
    first_block = readme.split('```')[1]
    assert 'make demo' in first_block and 'make test' in first_block
    ci = (ROOT / '.ci' / 'run').read_text()
    assert 'make test' in ci
