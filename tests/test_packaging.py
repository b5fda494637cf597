"""`pip install .` of the package works: the wheel carries the plugins, scenes and models it needs.

Oracle: a wheel built from this checkout, unpacked into an empty folder, run from a folder
outside the checkout, renders a bundled scene through the plugin it carries.
"""

import os
import subprocess
import sys
import zipfile

import numpy as np


def test_wheel_carries_plugins_and_scenes_and_renders(tmp_path):
    wheels = tmp_path / "wheels"
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                    "-w", str(wheels), root], check=True, capture_output=True)
    (wheel,) = wheels.glob("biolab-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert {"biolab/plugins/retina.py", "biolab/plugins/layouts/sunflower.py",
            "biolab/scenes/foveation.xml", "biolab/scenes/reaching.xml", "biolab/models/README.md"} <= names
    assert {f"biolab/models/motor/{c}/{p}.pt" for c in ("neck", "left_arm", "right_arm", "left_leg", "right_leg")
            for p in ("voluntary", "reflex")} <= names

    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = dict(os.environ, PYTHONPATH=str(site))
    probe = ("import biolab, biolab.resources as r; print(biolab.__file__); print(r.plugins_dir()); "
             "print('sunflower' in biolab.available_layouts()); print(r.models_dir())")
    out = subprocess.run([sys.executable, "-c", probe], cwd=work, env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    assert out[0].startswith(str(site)) and out[1] == str(site / "biolab" / "plugins") and out[2] == "True"
    assert out[3] == str(site / "biolab" / "models")

    done = subprocess.run([sys.executable, "-m", "biolab", "onv", "foveation", "--spp", "1",
                           "-o", "onv.npz"], cwd=work, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert np.load(work / "onv.npz")["onv"].shape == (10800,)
