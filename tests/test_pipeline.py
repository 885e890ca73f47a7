"""The pipeline runner: validation, order, caching (PIPELINE files are data)."""

import json

import pytest

from phm import pipeline as P
from phm.steps import number


@pytest.fixture()
def counting_kinds():
    calls = []

    @P.register_step("t_source", {"value": number()}, input_keys=set(), file_keys={"recipe"})
    def source(step, inputs, out):
        calls.append(step.name)
        (out / "v.txt").write_text(str(step.settings.get("value")))
        return {"value_file": str(out / "v.txt")}

    @P.register_step("t_double", {"factor": number()})
    def double(step, inputs, out):
        calls.append(step.name)
        v = float(open(inputs["input"]["value_file"]).read())
        (out / "v.txt").write_text(str(v * step.settings.get("factor", 2)))
        return {"value_file": str(out / "v.txt"), "report": str(out / "v.txt")}

    yield calls
    for k in ("t_source", "t_double"):
        P.STEP_KINDS.pop(k, None)


def write(tmp_path, text, name="p.toml"):
    f = tmp_path / name
    f.write_text(text)
    return f


def test_runs_in_dependency_order_and_caches(tmp_path, counting_kinds):
    (tmp_path / "r.toml").write_text("x = 1\n")
    f = write(tmp_path, f'''name = "t"
output = "{tmp_path / 'out'}"
[[step]]
name = "b"
kind = "t_double"
input = "a"
factor = 3
[[step]]
name = "a"
kind = "t_source"
value = 2
recipe = "r.toml"
''')
    pipe = P.load_pipeline(f)
    assert [s.name for s in pipe.steps] == ["a", "b"]
    s1 = P.run_pipeline(pipe, echo=lambda m: None)
    assert counting_kinds == ["a", "b"]
    assert open(s1["steps"][1]["outputs"]["value_file"]).read() == "6.0"
    s2 = P.run_pipeline(P.load_pipeline(f), echo=lambda m: None)
    assert counting_kinds == ["a", "b"] and [s["status"] for s in s2["steps"]] == ["cached", "cached"]
    assert s2["reports"] == [s1["steps"][1]["outputs"]["report"]]
    # a changed setting of b reruns b only; a changed recipe file reruns both
    f.write_text(f.read_text().replace("factor = 3", "factor = 4"))
    P.run_pipeline(P.load_pipeline(f), echo=lambda m: None)
    assert counting_kinds == ["a", "b", "b"]
    (tmp_path / "r.toml").write_text("x = 2\n")
    P.run_pipeline(P.load_pipeline(f), echo=lambda m: None)
    assert counting_kinds == ["a", "b", "b", "a", "b"]
    assert json.loads((tmp_path / "out" / "b" / "step.json").read_text())["kind"] == "t_double"


@pytest.mark.parametrize("body, words", [
    ('[[step]]\nname = "a"\nkind = "nope"\n', "step 'a'.kind: value 'nope' is not a step kind"),
    ('[[step]]\nname = "a"\nkind = "t_source"\ncolour = 1\n', "step 'a': key(s) ['colour']"),
    ('[[step]]\nname = "a"\nkind = "t_source"\nrecipe = "missing.toml"\n', "step 'a'.recipe: file 'missing.toml' not found"),
    ('[[step]]\nname = "a"\nkind = "t_double"\ninput = "zzz"\n', "refers to unknown step 'zzz'"),
    ('[[step]]\nname = "a"\nkind = "t_double"\ninput = "b"\n[[step]]\nname = "b"\nkind = "t_double"\ninput = "a"\n',
     "cycle in inputs"),
    ('nam = "x"\n[[step]]\nname = "a"\nkind = "t_source"\n', "key(s) ['nam']"),
    ('name = "x"\n', "the pipeline has no steps"),
])
def test_bad_pipeline_files_name_the_file_and_key(tmp_path, counting_kinds, body, words):
    f = write(tmp_path, body)
    with pytest.raises(ValueError) as err:
        P.load_pipeline(f)
    assert str(f) in str(err.value) and words in str(err.value)


def test_feature_table_pipeline_through_the_cli(tmp_path):
    """table -> split -> train -> evaluate via `phm run`, a second run is a no-op."""
    import subprocess
    import sys

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    from test_diagnosis import synthetic_table

    synthetic_table(60, 4, seed=9).to_parquet(tmp_path / "features.parquet")
    f = write(tmp_path, f'''name = "table-demo"
output = "{tmp_path / 'out'}"
[[step]]
name = "features"
kind = "table"
path = "features.parquet"
[[step]]
name = "split"
kind = "split"
input = "features"
test_fraction = 0.4
[[step]]
name = "detector"
kind = "train"
input = "split"
task = "detection"
[[step]]
name = "evaluation"
kind = "evaluate"
input = "detector"
''')
    run = lambda: subprocess.run([sys.executable, "-m", "phm.cli", "run", str(f), "--json"],  # noqa: E731
                                 capture_output=True, text=True)
    first = run()
    assert first.returncode == 0, first.stderr
    s1 = json.loads(first.stdout)
    assert [s["status"] for s in s1["steps"]] == ["ran"] * 4
    assert s1["reports"] and s1["reports"][0].endswith("evaluation.html")
    assert (tmp_path / "out" / "evaluation" / "evaluation.html").exists()
    second = json.loads(run().stdout)
    assert [s["status"] for s in second["steps"]] == ["cached"] * 4
