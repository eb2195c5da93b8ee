"""Where identify's "before" calibration comes from: the firmware's model weighs with the
machine's calibration where it holds that model, else with the one `felfw payload calibrate`
makes of the data set's calibration runs, and `baseline.weighing` names the one it used; runs
that cannot calibrate the firmware's model are one line, said once, before anything is fitted."""

from __future__ import annotations

import pytest

from tests.cli_inproc import run_felfw as _felfw

from felfw.config import load_config
from felfw.dataset import write_dataset
from felfw.errors import DataError
from felfw.estimation.offline import calibrate_dataset, estimate_run
from felfw.estimation.regressors import PayloadRegressors
from felfw.identify.pipeline import FirmwareModel, identify
from felfw.model import LoaderModel

from .analytic import analytic_dataset

RUNS_CALIBRATION = "calibrated on the calibration runs as `felfw payload calibrate` does"
# loaded calibration lifts only (payload / FS, speed deg/s, tool world angle deg, lowering): the
# lift chamber reads 40-54 bar at least through each of them
LOADED_LIFTS = [(0.5, 4.0, -10.0, False), (0.9, 6.0, 15.0, False), (0.7, 8.0, 5.0, False), (0.6, 5.0, 0.0, False)]


@pytest.fixture(scope="module")
def machine():
    model = LoaderModel.from_config(load_config("RL-80", "bucket-200"))
    return model, PayloadRegressors(model)


def _before_kg(ident) -> dict:
    return {r.file: r.before.estimate_kg for r in ident.runs if r.role == "test"}


def test_before_names_the_calibration_it_weighs_with(machine):
    """A machine calibration without the firmware's method is not what weighs: the runs' own
    calibration is, and weighing says so (it used to name the file); one with it weighs, named
    by its file. Each "before" is the payload tool's weighing with that calibration, and the two
    differ (the file is calibrated on a transducer reading 2.5 % high), so the name could be wrong."""
    model, terms = machine
    ds = analytic_dataset(model, "null")
    own = calibrate_dataset(ds, terms, only=("friction",))
    other = calibrate_dataset(analytic_dataset(model, "pressure-gain"), terms, only=("friction", "moment"))
    moment_only = calibrate_dataset(ds, terms, only=("moment",))
    for firmware, cal, source in (
            (FirmwareModel("friction", moment_only, "test", "moment-only.yaml"), own, RUNS_CALIBRATION),
            (FirmwareModel("friction", other, "test", "gain.yaml"), other, "calibration gain.yaml")):
        ident = identify(ds, terms, firmware=firmware, discover=False, nest=False)
        assert ident.before_weighing == f"the firmware's friction model, {source} (felfw payload estimate)"
        tool = {r.file: estimate_run(r, terms, cal, "friction").estimate_kg for r in ds.test_runs}
        assert _before_kg(ident) == pytest.approx(tool, abs=0.01)  # kg
    # the two calibrations weigh the same lifts apart by far more than the tolerance above
    apart = [abs(estimate_run(r, terms, own, "friction").estimate_kg - estimate_run(r, terms, other, "friction").estimate_kg)
             for r in ds.test_runs]
    assert max(apart) > 5.0, apart  # kg


def test_runs_that_cannot_calibrate_the_firmwares_model_are_one_line(machine, tmp_path, capsys):
    """Loaded lifts only, on a machine config whose relief valve is set at 40 bar: the payload
    tool takes no sample within 10 bar of the relief as steady (the valve sets the pressure
    there, not the load), so it has nothing to calibrate on. identify takes a run's samples as
    the payload tool does, so it says the same, in one line, exit 2, before fitting anything,
    whichever model is declared (until stop 25 it fitted a declared model to the samples at
    relief, taking the valve's pressure for the load's)."""
    model, _ = machine
    ds = analytic_dataset(model, "null", calibration=LOADED_LIFTS)
    root = write_dataset(tmp_path / "lifts", ds.loader, ds.implement, ds.runs).root
    config = tmp_path / "relief-40.yaml"
    config.write_text("hydraulics:\n  relief_pressure_bar: 40\n")
    code, _, err = _felfw(capsys, "payload", "calibrate", str(root), "-c", str(config), "-o", str(tmp_path / "cal.yaml"))
    why = "no calibration run has a constant-velocity lift or lowering"
    assert code == 2 and err.strip() == f"felfw: {root}: {why}", err
    code, out, err = _felfw(capsys, "identify", str(root), "-c", str(config), "--json")
    assert code == 2 and out == "", out
    assert err.strip() == f"felfw: {root}: {why}", err
    for declared in (None, "moment"):
        with pytest.raises(DataError, match=why):
            identify(ds, PayloadRegressors(model, relief_pressure_Pa=40e5), declared, discover=False, nest=False)
    # at RL-80's own relief setting the same lifts identify, weighed as the payload tool weighs them
    nominal = PayloadRegressors.from_config(load_config("RL-80", "bucket-200"))
    ident = identify(ds, nominal, "moment", discover=False, nest=False)
    assert ident.before_weighing == "the declared model moment as identified (felfw payload estimate --calibration)"
    assert all(r.before.estimate_kg is not None for r in ident.runs)
