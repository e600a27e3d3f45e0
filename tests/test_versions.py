"""A run's software versions: recorded once at the start, again only when a resume runs under others."""

import json
from importlib import metadata

import torch

from ddpg_trl.versions import MACHINE_FIELDS, PACKAGES, read_versions, record_versions, software_versions


def test_versions_are_the_installed_ones():
    versions = software_versions()
    assert list(versions) == list(PACKAGES)
    assert versions["torch"] == metadata.version("torch")
    assert versions["dm_control"] == metadata.version("dm_control")


def test_a_resume_under_other_versions_adds_an_entry_and_names_what_changed(tmp_path):
    assert record_versions(tmp_path, 0) is None
    assert record_versions(tmp_path, 50_000) is None  # the same software: nothing added
    assert [e["frames"] for e in read_versions(tmp_path)] == [0]

    entries = json.loads((tmp_path / "versions.json").read_text())
    entries[0]["versions"]["mujoco"] = "3.1.0"
    (tmp_path / "versions.json").write_text(json.dumps(entries))
    note = record_versions(tmp_path, 60_000)
    assert note is not None and f"mujoco 3.1.0 -> {metadata.version('mujoco')}" in note
    assert "torch" not in note
    assert [e["frames"] for e in read_versions(tmp_path)] == [0, 60_000]


def test_a_run_records_its_processor_and_a_resume_on_another_adds_an_entry(tmp_path):
    """The same software on another CPU can give other numbers once learning starts, so a run names its CPU and the
    instruction set torch's kernels use, and a resume on another processor (or from a record without one) says
    so."""
    record_versions(tmp_path, 0)
    (entry,) = read_versions(tmp_path)
    assert set(MACHINE_FIELDS) <= set(entry["versions"])
    assert entry["versions"]["torch_cpu_kernels"] == torch.backends.cpu.get_cpu_capability()
    assert entry["versions"]["cpu"]

    entry["versions"]["cpu"] = "another CPU"
    del entry["versions"]["torch_cpu_kernels"]
    (tmp_path / "versions.json").write_text(json.dumps([entry]))
    note = record_versions(tmp_path, 40_000)
    assert note is not None and "cpu another CPU -> " in note and "torch_cpu_kernels not recorded -> " in note
    assert "mujoco" not in note


def test_an_unreadable_file_reads_as_no_record(tmp_path):
    (tmp_path / "versions.json").write_text("{not json")
    assert read_versions(tmp_path) == []


def test_the_benchmark_constraints_pin_every_recorded_package():
    """`pip install -c benchmarks/constraints.txt` reproduces the versions the results name."""
    from tests.conftest import REPO

    pins = {}
    for line in (REPO / "benchmarks" / "constraints.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, sep, version = line.partition("==")
            assert sep and version, f"not an exact pin: {line!r}"
            pins[name.lower().replace("_", "-")] = version
    for package in PACKAGES[1:]:  # all but the interpreter
        assert package.replace("_", "-") in pins, f"{package} is not pinned"


def test_a_run_records_its_torch_threads_and_a_resume_on_another_count_says_so(tmp_path):
    """threads=auto picks the count per machine, and the paper preset's numbers depend on it, so a run names it
    and a resume at another count says so."""
    torch.set_num_threads(1)
    record_versions(tmp_path, 0)
    assert read_versions(tmp_path)[0]["versions"]["torch_threads"] == 1
    torch.set_num_threads(2)
    note = record_versions(tmp_path, 20_000)
    assert note is not None and "torch_threads 1 -> 2" in note and "mujoco" not in note
    assert [e["frames"] for e in read_versions(tmp_path)] == [0, 20_000]
