"""Bundle build / verify / inspect and safe loading: tampering, traversal, symlinks, schema versions."""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from benchmarks.untrained_bundle import make_run
from .conftest import REPO

pytest.importorskip("torch")

from towerkit.bundle import open_bundle, verify_bundle  # noqa: E402
from towerkit.export import build_bundle  # noqa: E402
from towerkit.detect.spec import DetectorSpec  # noqa: E402
from towerkit.errors import BundleError, ModelMismatchError  # noqa: E402

TOWERKIT = Path(sys.executable).with_name("towerkit")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, registry):
    return make_run(tmp_path_factory.mktemp("run") / "run", registry)


@pytest.fixture(scope="module")
def built(tmp_path_factory, run_dir):
    out = tmp_path_factory.mktemp("bundle") / "WSSS-02L.tkb"
    return build_bundle(run_dir, out, DetectorSpec(backend="contrast", settings={"k_sigma": 6.5}))


@pytest.fixture()
def bundle_copy(built, tmp_path):
    target = tmp_path / "copy.tkb"
    shutil.copytree(built.path, target)
    return target


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(TOWERKIT), *args], capture_output=True, text=True, cwd=REPO)


def test_built_bundle_verifies_and_records_everything(built, registry):
    report = verify_bundle(built.path)
    assert report.ok, report.first_failure
    assert [c.name for c in report.checks] == [
        "files, checksums and schemas", "models load", "model signatures", "smoke inference", "detector assets",
        "detector backend", "detector runs"]
    m = built.manifest
    assert (m.airport.icao, m.airport.runway, m.camera_ids) == ("WSSS", "02L", ("wsss-cam1", "wsss-cam2"))
    from towerkit.descriptors import descriptor_sha256

    assert m.cameras[0].sha256 == descriptor_sha256(registry.camera("wsss-cam1"))
    listed = {f.path for f in m.files}
    on_disk = {p.relative_to(built.path).as_posix() for p in built.path.rglob("*") if p.is_file()}
    assert on_disk == listed | {"manifest.json"}
    assert m.estimator.inputs[0].shape == ("batch", "cameras", 32) and m.estimator.opset >= 17
    assert m.metrics["test"]["euclidean_m_mean"] == 123.0 and m.training["dataset"]["note"] == "random test model"
    assert built.parity_estimate <= 1e-5
    bundle = open_bundle(built.path)
    assert bundle.detector.settings == {"k_sigma": 6.5} and bundle.cameras[1].id == "wsss-cam2"


def test_zip_bundle_round_trips(run_dir, tmp_path):
    result = build_bundle(run_dir, tmp_path / "WSSS-02L.zip")
    assert zipfile.is_zipfile(result.path)
    assert verify_bundle(result.path).ok
    with pytest.raises(BundleError, match="already exists"):
        build_bundle(run_dir, result.path)


def test_tampered_file_fails_verify_naming_it(bundle_copy):
    path = bundle_copy / "models" / "estimator.onnx"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    report = verify_bundle(bundle_copy)
    assert not report.ok
    assert "'models/estimator.onnx' was altered" in report.first_failure.detail
    result = cli("bundle", "verify", str(bundle_copy))
    assert result.returncode == 2
    assert "models/estimator.onnx" in result.stderr and len(result.stderr.strip().splitlines()) == 1
    with pytest.raises(BundleError, match="models/estimator.onnx"):
        open_bundle(bundle_copy)


def test_descriptor_edit_with_fixed_checksums_is_still_caught(bundle_copy):
    """Someone who edits a camera pose and recomputes the file checksum still fails the descriptor hash."""
    import hashlib

    path = bundle_copy / "cameras" / "wsss-cam1.yaml"
    text = path.read_text().replace("azimuth_deg: 207.3", "azimuth_deg: 208.3")
    assert "208.3" in text
    path.write_text(text)
    manifest = json.loads((bundle_copy / "manifest.json").read_text())
    for entry in manifest["files"]:
        if entry["path"] == "cameras/wsss-cam1.yaml":
            entry["sha256"], entry["size_bytes"] = hashlib.sha256(text.encode()).hexdigest(), len(text.encode())
    (bundle_copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(BundleError, match=r"cameras/wsss-cam1.yaml: descriptor content does not match"):
        open_bundle(bundle_copy)


def test_unlisted_file_and_unknown_schema_are_refused(bundle_copy):
    (bundle_copy / "extra.onnx").write_bytes(b"x")
    with pytest.raises(BundleError, match="'extra.onnx' is not listed"):
        open_bundle(bundle_copy)
    (bundle_copy / "extra.onnx").unlink()
    manifest = json.loads((bundle_copy / "manifest.json").read_text())
    manifest["schema_version"] = 99
    (bundle_copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(BundleError, match="unknown schema_version 99"):
        open_bundle(bundle_copy)


def test_wrong_smoke_expectation_fails_the_smoke_check(bundle_copy):
    manifest = json.loads((bundle_copy / "manifest.json").read_text())
    manifest["smoke"]["expected_normalised"][0][0] += 1e-3
    (bundle_copy / "manifest.json").write_text(json.dumps(manifest))
    report = verify_bundle(bundle_copy)
    assert [c.name for c in report.checks if not c.ok] == ["smoke inference"]
    assert "1.00e-03" in report.first_failure.detail


def test_model_with_external_data_is_refused_even_with_fixed_checksums(bundle_copy):
    import hashlib

    import onnx

    path = bundle_copy / "models" / "estimator.onnx"
    proto = onnx.load_model_from_string(path.read_bytes())
    tensor = proto.graph.initializer[0]
    tensor.ClearField("raw_data")
    tensor.data_location = onnx.TensorProto.EXTERNAL
    entry = tensor.external_data.add()
    entry.key, entry.value = "location", "/etc/shadow"
    data = proto.SerializeToString()
    path.write_bytes(data)
    manifest = json.loads((bundle_copy / "manifest.json").read_text())
    for item in manifest["files"]:
        if item["path"] == "models/estimator.onnx":
            item["sha256"], item["size_bytes"] = hashlib.sha256(data).hexdigest(), len(data)
    (bundle_copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(BundleError, match=r"models/estimator.onnx: tensor .* uses external data \('/etc/shadow'\)"):
        open_bundle(bundle_copy)


def _zip_with(tmp_path: Path, built_path: Path, extra: zipfile.ZipInfo, data: bytes = b"x") -> Path:
    out = tmp_path / "evil.zip"
    with zipfile.ZipFile(out, "w") as archive:
        for file in sorted(built_path.rglob("*")):
            if file.is_file():
                archive.write(file, file.relative_to(built_path).as_posix())
        archive.writestr(extra, data)
    return out


@pytest.mark.parametrize("name", ["../evil.txt", "models/../../evil.txt", "/etc/evil", "C:/evil.txt", "a\\..\\b"])
def test_zip_with_unsafe_paths_is_refused(built, tmp_path, name):
    archive = _zip_with(tmp_path, built.path, zipfile.ZipInfo(name))
    with pytest.raises(BundleError, match="refused archive entry"):
        open_bundle(archive)
    assert not (tmp_path.parent / "evil.txt").exists()
    assert not verify_bundle(archive).ok


def test_zip_with_symlink_entry_is_refused(built, tmp_path):
    info = zipfile.ZipInfo("models/link.onnx")
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    archive = _zip_with(tmp_path, built.path, info, b"/etc/passwd")
    with pytest.raises(BundleError, match="symlinks are not allowed"):
        open_bundle(archive)


def test_unlisted_zip_member_is_refused_before_it_is_decompressed(built, tmp_path):
    """A member the manifest does not list is refused by name; its content (here corrupt: reading it would fail
    its CRC) is never decompressed. A listed member whose header claims another size is refused the same way."""
    archive = _zip_with(tmp_path, built.path, zipfile.ZipInfo("junk.bin"), b"\0" * 100_000)
    data = bytearray(archive.read_bytes())
    with zipfile.ZipFile(archive) as z:
        info = z.getinfo("junk.bin")
        start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    data[start:start + 64] = b"\xff" * 64  # the stored bytes of junk.bin, now corrupt
    archive.write_bytes(bytes(data))
    with pytest.raises(BundleError, match="file 'junk.bin' is not listed in manifest.json"):
        open_bundle(archive)
    with zipfile.ZipFile(archive) as z:
        with pytest.raises(zipfile.BadZipFile):
            z.read("junk.bin")  # what decompressing it would have met


def test_directory_with_symlink_is_refused(bundle_copy):
    os.symlink("/etc/hostname", bundle_copy / "cameras" / "link.yaml")
    with pytest.raises(BundleError, match="cameras/link.yaml is a symlink"):
        open_bundle(bundle_copy)


def test_build_refuses_changed_camera_descriptor(run_dir, descriptor_tree, tmp_path):
    path = descriptor_tree / "cameras" / "WSSS" / "wsss-cam2.yaml"
    path.write_text(path.read_text().replace("elevation_deg: 1.92", "elevation_deg: 2.02"))
    with pytest.raises(ModelMismatchError, match="wsss-cam2.*differs from the descriptor the model was trained with"):
        build_bundle(run_dir, tmp_path / "b.tkb", root=descriptor_tree)
    assert not (tmp_path / "b.tkb").exists()


def test_cli_build_inspect(run_dir, tmp_path):
    from typer.testing import CliRunner

    from towerkit.cli.main import app
    from towerkit.errors import DetectorError

    out = tmp_path / "cli.zip"
    runner = CliRunner()
    result = runner.invoke(app, ["bundle", "build", "--model", str(run_dir), "--out", str(out), "--setting", "k_sigma=6",
                                 "--tiling", "roi_tile_px=192", "--mode", "tiled"])
    assert result.exit_code == 0, result.output
    assert "ONNX vs torch" in result.output and zipfile.is_zipfile(out)
    bundle = open_bundle(out)
    assert bundle.detector.tiling.roi_tile_px == 192 and bundle.detector.mode == "tiled"
    assert bundle.detector.settings == {"k_sigma": 6}
    shown = cli("bundle", "inspect", str(out))
    assert shown.returncode == 0 and "wsss-cam2" in shown.stdout and "features float32[batch, cameras, 32]" in shown.stdout
    # the sigma table the temporal estimators will trust: sqrt(20^2 + 16^2) m at 2 NM from the run's validation bins
    assert "validation RMS along, m" in shown.stdout and "2 NM 26, 4 NM 51" in shown.stdout
    assert "one camera alone" not in shown.stdout  # this run scored no one-view table
    bad = runner.invoke(app, ["bundle", "build", "--model", str(run_dir), "--out", str(tmp_path / "x.tkb"),
                              "--detector", "nope"])
    assert isinstance(bad.exception, DetectorError) and "unknown detector 'nope'" in str(bad.exception)
    assert not (tmp_path / "x.tkb").exists()


def test_external_data_inside_a_local_function_is_refused():
    """`model.functions` hold nodes too: a Constant there pointing at external data is refused like one in the graph."""
    import onnx
    from onnx import TensorProto, helper

    from towerkit.bundle.sessions import check_no_external_data

    tensor = helper.make_tensor("c", TensorProto.FLOAT, [1], [1.0])
    tensor.ClearField("float_data")
    tensor.data_location = TensorProto.EXTERNAL
    entry = tensor.external_data.add()
    entry.key, entry.value = "location", "/etc/shadow"
    function = helper.make_function("local", "F", [], ["y"], [helper.make_node("Constant", [], ["y"], value=tensor)],
                                    [helper.make_opsetid("", 17)])
    graph = helper.make_graph([helper.make_node("F", [], ["out"], domain="local")], "g", [],
                              [helper.make_tensor_value_info("out", TensorProto.FLOAT, [1])])
    model = helper.make_model(graph, functions=[function],
                              opset_imports=[helper.make_opsetid("", 17), helper.make_opsetid("local", 1)])
    with pytest.raises(BundleError, match=r"m.onnx: tensor 'c' uses external data \('/etc/shadow'\)"):
        check_no_external_data(model.SerializeToString(), "m.onnx")
    assert onnx.load_model_from_string(model.SerializeToString()).functions[0].name == "F"
