"""Keyframes for the trolley scenario from synthetic inputs rendered from the scene (with ground truth).

python examples/perceive_synthetic.py
"""

import json
from pathlib import Path

import numpy as np

from locoman.perception.pipeline import load_observations, perceive
from locoman.perception.synthetic_inputs import write_synthetic_inputs

folder = Path("synthetic_trolley")
truth = write_synthetic_inputs("trolley", folder)  # images + mask/depth/pool/pose sidecars + truth.json
keyframes = perceive("trolley", load_observations(folder, "trolley"))
keyframes.save(folder / "keyframes.json")
for kf in keyframes.keyframes:
    true = truth["subtasks"][kf.subtask]["contacts"]
    errors = [np.linalg.norm(np.subtract(c.position, true[c.end_effector])) for c in kf.contacts]
    print(kf.subtask, "contact errors [cm]:", np.round(100 * np.array(errors), 1))
print(json.dumps(keyframes.keyframes[0].provenance["registration"]))
