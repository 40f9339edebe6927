"""Write a LeRobotDataset v3.0 with lerobot's own writer (video features), from our export's frames."""
import io, sys, shutil
import numpy as np
import pyarrow.parquet as pq
from PIL import Image
from lerobot.datasets.lerobot_dataset import LeRobotDataset
src, out, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
t = pq.read_table(f"{src}/data/chunk-000/file-000.parquet").to_pydict()
import json
info = json.loads(open(f"{src}/meta/info.json").read())
names = info["features"]["observation.state"]["names"]
views = ["ego", "left_wrist", "right_wrist"]
side = 64
features = {"observation.state": {"dtype": "float32", "shape": (len(names),), "names": names},
            "action": {"dtype": "float32", "shape": (len(names),), "names": names},
            **{f"observation.images.{v}": {"dtype": "video", "shape": (side, side, 3), "names": ["height", "width", "channels"]} for v in views}}
shutil.rmtree(out, ignore_errors=True)
ds = LeRobotDataset.create("local/lerobot_written", fps=15, root=out, features=features, robot_type="xr1_bimanual", use_videos=True, vcodec=sys.argv[4] if len(sys.argv) > 4 else "libsvtav1")
task = "pick up the green cube and drop it in the bin"
for ep in range(2):
    for i in range(n):
        k = (i + ep * 7) % len(t["index"])
        frame = {"observation.state": np.asarray(t["observation.state"][k], np.float32),
                 "action": np.asarray(t["action"][k], np.float32), "task": task if ep == 0 else "put the red cube in the bin"}
        for v in views:
            img = Image.open(io.BytesIO(t[f"observation.images.{v}"][k]["bytes"])).resize((side, side))
            frame[f"observation.images.{v}"] = np.asarray(img)
        ds.add_frame(frame)
    ds.save_episode()
ds.finalize()
print("written", ds.num_episodes, ds.num_frames)
