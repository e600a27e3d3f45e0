"""A non-editable install (a built wheel) finds its configs and trains, away from the source tree."""

import subprocess
import sys

from tests.conftest import REPO, TINY


def test_wheel_ships_configs_and_trains(tmp_path):
    wheels, site = tmp_path / "wheels", tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(REPO), "--no-deps", "--no-build-isolation",
                    "-w", str(wheels), "-q"], check=True, capture_output=True)
    wheel = next(wheels.glob("ddpg_trl-*.whl"))
    subprocess.run([sys.executable, "-m", "pip", "install", str(wheel), "--no-deps", "--target", str(site), "-q"],
                   check=True, capture_output=True)
    env = {"PYTHONPATH": str(site), "MUJOCO_GL": "egl", "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    where = subprocess.run([sys.executable, "-c", "import ddpg_trl, ddpg_trl.config as c; "
                            "print(ddpg_trl.__file__); print(c.config_dir()); print(len(c.available_tasks()))"],
                           cwd=tmp_path, env=env, capture_output=True, text=True, check=True).stdout.split()
    assert where[0].startswith(str(site)) and where[1].startswith(str(site))
    assert int(where[2]) >= 17
    proc = subprocess.run([sys.executable, "-m", "ddpg_trl.train", "+task=pendulum", *TINY,
                           f"hydra.run.dir={tmp_path / 'run'}"], cwd=tmp_path, env=env, capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (tmp_path / "run" / "checkpoints" / "latest.pt").is_file()
