"""Load an xr1 export (python -m xr1_policy_node.data export ... --lerobot DIR) with lerobot's own
LeRobotDataset and check every frame's state, action and ego image against the parquet.

Run with the separate environment of scripts/lerobot_compat/README.md:
    /tmp/lrvenv/bin/python scripts/lerobot_compat/read_our_export.py DIR
"""

import io
import sys

import numpy as np
import pyarrow.parquet as pq
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from PIL import Image

root = sys.argv[1]
ds = LeRobotDataset("local/xr1_export", root=root)
print("lerobot loaded:", ds.num_episodes, "episodes", ds.num_frames, "frames, fps", ds.fps,
      "features", sorted(ds.features))
table = pq.read_table(f"{root}/data/chunk-000/file-000.parquet").to_pydict()
bad = 0
# lerobot hands float features to torch as float32: our float64 columns, rounded
for i in range(len(ds)):
    item = ds[i]
    bad += not np.array_equal(item["observation.state"].numpy(),
                              np.asarray(table["observation.state"][i], np.float32))
    bad += not np.array_equal(item["action"].numpy(), np.asarray(table["action"][i], np.float32))
    png = np.asarray(Image.open(io.BytesIO(table["observation.images.ego"][i]["bytes"])))
    got = (item["observation.images.ego"].numpy().transpose(1, 2, 0) * 255).round().astype(np.uint8)
    bad += not np.array_equal(got, png)
print("task of frame 0:", ds[0]["task"])
print("mismatches:", bad, "of", 3 * len(ds))
print("state mean shape in lerobot's stats:", np.asarray(ds.meta.stats["observation.state"]["mean"]).shape)
