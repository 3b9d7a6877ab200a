"""The k-fold protocol and batch prediction on a Dask cluster: the same runs, scores and dances as locally."""

from __future__ import annotations

import json
import shutil

import pytest

from choreo.baselines.cau.batch import music_files, predict_many
from choreo.baselines.cau.protocol import Variant, crossval
from choreo.baselines.cau.remote import fold_mapper, pack_run, unpack_run
from choreo.baselines.cau.train import TrainConfig, save_run, train
from choreo.cli import main
from choreo.dataset import cluster as cl
from choreo.dataset.cluster import Cluster
from choreo.dataset.music.pipeline import run_features

pytestmark = pytest.mark.slow  # training, clusters, servers or pipelines: minutes in all

VARIANTS = [
    Variant("ngram", TrainConfig(model="ngram")),
    Variant("choreonet", TrainConfig(model="choreonet", epochs=3, patience=3)),
]


@pytest.fixture(scope="module")
def featured(tmp_path_factory):
    from choreo.dataset.demo import build_demo
    from choreo.dataset.store import Dataset

    root = tmp_path_factory.mktemp("cluster-runs") / "ds"
    run_features(build_demo(root), workers=1)
    return Dataset.open(root)


@pytest.fixture(scope="module")
def cluster():
    with Cluster("local:2") as c:
        yield c


def _files(root):
    return {p.relative_to(root).as_posix(): p for p in sorted(root.rglob("*")) if p.is_file()}


def test_crossval_on_a_cluster_equals_the_sequential_loop(featured, cluster, tmp_path):
    local = crossval(featured, VARIANTS, n_folds=2, out=tmp_path / "local", log=lambda m: None)
    far = crossval(
        featured, VARIANTS, n_folds=2, out=tmp_path / "far", log=lambda m: None, map_folds=fold_mapper(cluster)
    )

    def table(res):  # as JSON, where NaN (a share over no steps) equals NaN
        return json.dumps(
            [(r.variant, r.fold, r.mode, r.metrics, r.best_epoch, r.epochs) for r in res.results] + [res.per_type]
        )

    assert len(local.results) == 2 * 2 * 3 and table(far) == table(local)
    a, b = _files(tmp_path / "local"), _files(tmp_path / "far")
    assert a.keys() == b.keys() and "choreonet/fold1/weights.safetensors" in a
    for name, p in a.items():
        if name.endswith(("generated.json", "weights.safetensors", "folds.json", "history.json")):
            assert p.read_bytes() == b[name].read_bytes(), name
        elif name.endswith("run.json"):  # all but the training time
            x, y = json.loads(p.read_text()), json.loads(b[name].read_text())
            assert x.pop("train_s") > 0 and y.pop("train_s") > 0 and x == y, name


def test_a_run_travels_as_its_files(featured):
    run, _ = train(featured, TrainConfig(model="choreonet", epochs=2, n_test=1))
    back = unpack_run(pack_run(run))
    assert back.history == run.history and back.best_epoch == run.best_epoch and back.lm_weight == run.lm_weight
    assert all((back.model.state_dict()[k] == v).all() for k, v in run.model.state_dict().items())


def test_crossval_command_with_cluster(featured, tmp_path, capsys, monkeypatch):
    ds = str(featured.root)
    assert (
        main(
            [
                "crossval",
                "cau",
                ds,
                "-o",
                str(tmp_path / "cv"),
                "--models",
                "ngram",
                "--folds",
                "2",
                "--cluster",
                "local:2",
            ]
        )
        == 0
    )
    out = capsys.readouterr()
    assert out.out.count("| ngram |") == 3 and "local:2: 2 workers train the folds" in out.err
    assert len(json.loads((tmp_path / "cv" / "results.json").read_text())["results"]) == 6
    monkeypatch.setattr(cl, "CONNECT_TIMEOUT_S", 1.0)
    assert (
        main(["crossval", "cau", ds, "-o", str(tmp_path / "no"), "--models", "ngram", "--cluster", "127.0.0.1:9"]) == 2
    )
    assert "no Dask scheduler answered within 1 s" in capsys.readouterr().err and not (tmp_path / "no").exists()


@pytest.fixture(scope="module")
def music_folder(featured, tmp_path_factory):
    """Both demo tracks' audio, and a file that is not music."""
    folder = tmp_path_factory.mktemp("music")
    for t in featured.read("tracks").itertuples():
        shutil.copy(featured.resolve(t.path), folder / f"{t.track_id}{featured.resolve(t.path).suffix}")
    (folder / "notes.mp3").write_bytes(b"ID3 not music at all" * 40)
    (folder / "readme.txt").write_text("not a music file name")
    return folder


@pytest.fixture(scope="module")
def waltz_run(featured, tmp_path_factory):
    run, _ = train(featured, TrainConfig(model="choreonet", epochs=3, n_test=1))
    out = tmp_path_factory.mktemp("run") / "r"
    save_run(run, out)
    return out


def test_batch_predict_on_a_cluster_equals_local(waltz_run, music_folder, cluster):
    files = music_files([str(music_folder)])
    assert [f.rsplit("/", 1)[1] for f in files] == ["demo-chacha.wav", "demo-waltz.wav", "notes.mp3"]
    local = predict_many(waltz_run, files, "W", start_s=3.0, end_s=30.0)
    far = predict_many(waltz_run, files, "W", cluster=cluster, start_s=3.0, end_s=30.0)
    for a, b in zip(local, far):
        assert a.music == b.music and a.ok == b.ok and a.error == b.error
        if a.ok:
            assert (
                a.prediction.steps == b.prediction.steps
                and a.prediction.settings == b.prediction.settings
                and b.worker.startswith("tcp://")
            )
            assert a.prediction.steps and a.prediction.start_beat == b.prediction.start_beat
    bad = far[2]
    assert not bad.ok and "not a readable audio file" in bad.error and bad.worker.startswith("tcp://")
    # the music by fsspec URL: the same dance; a URL that leads nowhere fails that file, naming the URL
    by_url, gone = predict_many(
        waltz_run,
        [f"file://{files[1]}", f"file://{music_folder}/gone.wav"],
        "W",
        cluster=cluster,
        start_s=3.0,
        end_s=30.0,
    )
    assert by_url.ok and by_url.prediction.steps == local[1].prediction.steps
    assert not gone.ok and gone.error.startswith(f"file://{music_folder}/gone.wav: cannot be read here")


def test_predict_command_over_a_folder(waltz_run, music_folder, cluster, tmp_path, capsys):
    """By the address of a running scheduler (this module's cluster; ``local:N`` from the command line is
    test_crossval_command_with_cluster's)."""
    out_json = tmp_path / "pred.json"
    assert (
        main(
            [
                "predict",
                str(waltz_run),
                str(music_folder),
                "--dance-type",
                "W",
                "--cluster",
                cluster.client.scheduler.address,
                "-o",
                str(out_json),
            ]
        )
        == 1
    )
    out, err = capsys.readouterr()
    assert f"cluster {cluster.client.scheduler.address}: 2 workers predict 3 files\n" in err
    assert "notes.mp3: FAILED on worker tcp://" in out and "2 files predicted, 1 failed" in out
    rows = json.loads(out_json.read_text())
    assert [bool(r["error"]) for r in rows] == [False, False, True] and all(r["steps"] for r in rows[:2])
    # the same folder locally: same lines for the good files, the bad one without a worker
    assert (
        main(
            [
                "predict",
                str(waltz_run),
                str(music_folder / "demo-waltz.wav"),
                str(music_folder / "notes.mp3"),
                "--dance-type",
                "W",
            ]
        )
        == 1
    )
    local = capsys.readouterr().out
    waltz = next(line for line in out.splitlines() if "demo-waltz.wav:" in line)
    assert waltz in local and "notes.mp3: FAILED " in local and "on worker" not in local
    (tmp_path / "afile").write_text("x")  # an output that cannot be written is refused before anything is predicted
    bad_out = ["predict", str(waltz_run), str(music_folder), "--dance-type", "W", "-o", str(tmp_path / "afile" / "p")]
    assert main(bad_out) == 2
    out, err = capsys.readouterr()
    assert "afile: is a file, where a folder is needed" in err and "predicted" not in out


def test_predict_into_is_not_for_a_cluster(waltz_run, music_folder, featured, capsys):
    before = featured.manifest().revision
    assert (
        main(
            [
                "predict",
                str(waltz_run),
                str(music_folder),
                "--dance-type",
                "W",
                "--cluster",
                "local:1",
                "--into",
                str(featured.root),
            ]
        )
        == 2
    )
    assert "only this process does" in capsys.readouterr().err and featured.manifest().revision == before
    assert main(["predict", str(waltz_run), str(music_folder / "missing.mp3"), "str", "--dance-type", "W"]) == 2
    assert "no such music file or folder" in capsys.readouterr().err
