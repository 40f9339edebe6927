"""Write a LeRobotDataset v3.0 with lerobot's own writer (AV1 video features) from the frames of an
xr1 export: two episodes of N frames, 64 x 64 views, two tasks (tests/fixtures/lerobot_v30_video).

    /tmp/lrvenv/bin/python scripts/lerobot_compat/write_with_lerobot.py XR1_EXPORT OUT N
"""

import io
import json
import shutil
import sys

import numpy as np
import pyarrow.parquet as pq
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from PIL import Image

src, out, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
table = pq.read_table(f"{src}/data/chunk-000/file-000.parquet").to_pydict()
names = json.loads(open(f"{src}/meta/info.json").read())["features"]["observation.state"]["names"]
views, side = ["ego", "left_wrist", "right_wrist"], 64
vector = {"dtype": "float32", "shape": (len(names),), "names": names}
features = {"observation.state": vector, "action": vector,
            **{f"observation.images.{v}": {"dtype": "video", "shape": (side, side, 3),
                                           "names": ["height", "width", "channels"]} for v in views}}
shutil.rmtree(out, ignore_errors=True)
ds = LeRobotDataset.create("local/lerobot_written", fps=15, root=out, features=features,
                           robot_type="xr1_bimanual", use_videos=True)
tasks = ["pick up the green cube and drop it in the bin", "put the red cube in the bin"]
for ep, task in enumerate(tasks):
    for i in range(n):
        k = (i + ep * 7) % len(table["index"])
        frame = {"observation.state": np.asarray(table["observation.state"][k], np.float32),
                 "action": np.asarray(table["action"][k], np.float32), "task": task}
        for v in views:
            img = Image.open(io.BytesIO(table[f"observation.images.{v}"][k]["bytes"])).resize((side, side))
            frame[f"observation.images.{v}"] = np.asarray(img)
        ds.add_frame(frame)
    ds.save_episode()
ds.finalize()
shutil.rmtree(f"{out}/images", ignore_errors=True)  # the writer's temporary frames
print("written", ds.num_episodes, "episodes", ds.num_frames, "frames")
