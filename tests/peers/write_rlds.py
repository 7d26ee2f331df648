"""Write a small RLDS dataset with the feature spec of OXE ``berkeley_gnm_sac_son``, by TFDS's own builder.

Runs in the peers venv (tensorflow-cpu + tensorflow-datasets), never in the project's venv::

    .venv-peers/bin/python tests/peers/write_rlds.py OUT_DIR --json VALUES.json [--episodes 3] [--steps 20]

Writes ``OUT_DIR/berkeley_gnm_sac_son/0.1.0/`` (dataset_info.json, features.json, TFRecord shards) and,
into ``--json FILE``, every value as TFDS's own reader returns it (images as the JPEG bytes' sha256 and
decoded pixels), for the test to compare. It wrote the committed fixture tests/data/rlds.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

import numpy as np  # noqa: E402
import tensorflow as tf  # noqa: E402
import tensorflow_datasets as tfds  # noqa: E402


def episode_values(index: int, steps: int) -> dict:
    """Deterministic values of one episode: a curving drive, smooth images that change per step."""
    t = np.arange(steps, dtype=np.float64)
    yaw = 0.05 * t * (1 if index % 2 == 0 else -1) + 0.3 * index
    x = np.cumsum(0.2 * np.cos(yaw)) + index
    y = np.cumsum(0.2 * np.sin(yaw)) - index
    state = np.stack([x, y, yaw], axis=1).astype(np.float32)
    images = []
    for k in range(steps):
        u = np.linspace(0, 1, 160)[None, :, None]
        v = np.linspace(0, 1, 120)[:, None, None]
        base = np.array([40 + 8 * k, 90 + 3 * index, 160 - 5 * k], dtype=np.float64)[None, None, :]
        img = np.clip(base + 60 * u - 40 * v, 0, 255).astype(np.uint8)
        images.append(img)
    action = np.diff(state[:, :2], axis=0, append=state[-1:, :2]).astype(np.float32)
    action_angle = np.concatenate([action, np.diff(state[:, 2:], axis=0, append=state[-1:, 2:])], axis=1)
    return {"state": state, "images": images, "action": action, "action_angle": action_angle.astype(np.float32)}


class BerkeleyGnmSacSon(tfds.core.GeneratorBasedBuilder):
    """The feature spec of OXE berkeley_gnm_sac_son (RLDS), with small generated episodes."""

    VERSION = tfds.core.Version("0.1.0")
    EPISODES = 3
    STEPS = 20

    def _info(self) -> tfds.core.DatasetInfo:
        step = tfds.features.FeaturesDict(
            {
                "observation": tfds.features.FeaturesDict(
                    {
                        "image": tfds.features.Image(shape=(120, 160, 3), dtype=np.uint8, encoding_format="jpeg"),
                        "state": tfds.features.Tensor(shape=(3,), dtype=np.float64),
                    }
                ),
                "action": tfds.features.Tensor(shape=(2,), dtype=np.float64),
                "action_angle": tfds.features.Tensor(shape=(3,), dtype=np.float64),
                "language_instruction": tfds.features.Text(),
                "is_first": tfds.features.Scalar(dtype=np.bool_),
                "is_last": tfds.features.Scalar(dtype=np.bool_),
                "is_terminal": tfds.features.Scalar(dtype=np.bool_),
                "reward": tfds.features.Scalar(dtype=np.float64),
                "discount": tfds.features.Scalar(dtype=np.float64),
            }
        )
        return tfds.core.DatasetInfo(
            builder=self,
            features=tfds.features.FeaturesDict(
                {
                    "steps": tfds.features.Dataset(step),
                    "episode_metadata": tfds.features.FeaturesDict({"file_path": tfds.features.Text()}),
                }
            ),
        )

    def _split_generators(self, dl_manager):
        return {"train": self._generate_examples()}

    def _generate_examples(self):
        for i in range(self.EPISODES):
            ep = episode_values(i, self.STEPS + i)
            n = len(ep["images"])
            steps = [
                {
                    "observation": {"image": ep["images"][k], "state": ep["state"][k].astype(np.float64)},
                    "action": ep["action"][k].astype(np.float64),
                    "action_angle": ep["action_angle"][k].astype(np.float64),
                    "language_instruction": "navigate to the goal",
                    "is_first": k == 0,
                    "is_last": k == n - 1,
                    "is_terminal": k == n - 1,
                    "reward": float(k == n - 1),
                    "discount": 1.0,
                }
                for k in range(n)
            ]
            yield f"episode_{i}", {"steps": steps, "episode_metadata": {"file_path": f"sacson/run_{i}"}}


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("out")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--shards", type=int, default=2)
    parser.add_argument("--json", required=True, help="where to write the values read back")
    args = parser.parse_args()
    BerkeleyGnmSacSon.EPISODES, BerkeleyGnmSacSon.STEPS = args.episodes, args.steps
    builder = BerkeleyGnmSacSon(data_dir=args.out)
    config = tfds.download.DownloadConfig(max_examples_per_split=None, num_shards=args.shards)
    builder.download_and_prepare(download_config=config)
    with open(args.json, "w") as f:
        json.dump({"data_dir": str(builder.data_dir), "episodes": read_back(builder.data_dir)}, f)
    return 0


def read_back(data_dir: str) -> list[dict]:
    """Every episode as TFDS's own reader returns it (file order, JPEG bytes undecoded and decoded)."""
    builder = tfds.builder_from_directory(data_dir)
    raw = builder.as_dataset(
        split="train",
        shuffle_files=False,
        decoders={"steps": {"observation": {"image": tfds.decode.SkipDecoding()}}},
    )
    out = []
    for episode in tfds.as_numpy(raw):
        steps = list(episode["steps"])
        jpegs = [bytes(s["observation"]["image"]) for s in steps]
        rgb = [tf.io.decode_jpeg(j).numpy() for j in jpegs]
        out.append(
            {
                "file_path": episode["episode_metadata"]["file_path"].decode(),
                "steps": len(steps),
                "state": [s["observation"]["state"].tolist() for s in steps],
                "action": [s["action"].tolist() for s in steps],
                "action_angle": [s["action_angle"].tolist() for s in steps],
                "language_instruction": [s["language_instruction"].decode() for s in steps],
                "is_first": [bool(s["is_first"]) for s in steps],
                "is_last": [bool(s["is_last"]) for s in steps],
                "jpeg_sha256": [hashlib.sha256(j).hexdigest() for j in jpegs],
                "rgb_mean": [float(im.mean()) for im in rgb],
                "rgb_pixel_0_0": [im[0, 0].tolist() for im in rgb],
            }
        )
    return out


if __name__ == "__main__":
    raise SystemExit(main())
