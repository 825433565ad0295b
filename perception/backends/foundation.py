"""The paper's image models, loaded lazily from local weights (extra ``[models]``; SAM2, Metric3D and WHAM
also need their own repositories installed). None of them can be downloaded or run on the CPU-only machines
this project is tested on; their loading and inference code follows each project's documented API, and every
constructor fails early with :class:`BackendUnavailable` naming what is missing.

| backend | paper role | weights (argument or environment variable) |
|---|---|---|
| :class:`FluxGenerator` | LDM image generation (FLUX) | ``LOCOMAN_FLUX_WEIGHTS``: a diffusers FluxPipeline folder |
| :class:`Florence2Detector` | open-vocabulary detection | ``LOCOMAN_FLORENCE2_WEIGHTS``: a Florence-2 folder |
| :class:`Sam2Segmenter` | box -> mask | ``LOCOMAN_SAM2_CHECKPOINT`` (+ ``config``: a sam2 config name) |
| :class:`Metric3DDepth` | metric depth | ``LOCOMAN_METRIC3D_REPO`` (clone) + ``LOCOMAN_METRIC3D_CHECKPOINT`` |
| :class:`Dinov2Matcher` | semantic correspondences | ``LOCOMAN_DINOV2_WEIGHTS``: a transformers DINOv2 folder |
| :class:`WhamPose` | 3D human pose | ``LOCOMAN_WHAM_ROOT``: a WHAM clone with its checkpoints and body models |
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from locoman.perception.backends.base import BackendUnavailable, Detection, HumanPose, require, weights_path


def _device(device: str | None, torch) -> str:
    return device or ("cuda" if torch.cuda.is_available() else "cpu")


class FluxGenerator:
    """Text-to-image with FLUX through diffusers' ``FluxPipeline``."""

    def __init__(
        self, weights=None, device: str | None = None, steps: int = 28, guidance: float = 3.5, size: int = 1024
    ):
        path = weights_path("LOCOMAN_FLUX_WEIGHTS", weights, "FLUX", "models")
        torch = require("torch", "models", "FLUX")
        diffusers = require("diffusers", "models", "FLUX")
        self.torch, self.device = torch, _device(device, torch)
        dtype = torch.bfloat16 if self.device == "cuda" else torch.float32
        self.pipe = diffusers.FluxPipeline.from_pretrained(str(path), torch_dtype=dtype).to(self.device)
        self.steps, self.guidance, self.size = steps, guidance, size

    def generate(self, prompt: str, seed: int = 0) -> np.ndarray:
        gen = self.torch.Generator(device=self.device).manual_seed(seed)
        out = self.pipe(
            prompt,
            height=self.size,
            width=self.size,
            guidance_scale=self.guidance,
            num_inference_steps=self.steps,
            generator=gen,
        )
        return np.asarray(out.images[0].convert("RGB"))


class Florence2Detector:
    """Open-vocabulary detection with Florence-2 (``<OPEN_VOCABULARY_DETECTION>`` task, transformers remote code)."""

    TASK = "<OPEN_VOCABULARY_DETECTION>"

    def __init__(self, weights=None, device: str | None = None):
        path = weights_path("LOCOMAN_FLORENCE2_WEIGHTS", weights, "Florence-2", "models")
        torch = require("torch", "models", "Florence-2")
        tf = require("transformers", "models", "Florence-2")
        self.torch, self.device = torch, _device(device, torch)
        self.processor = tf.AutoProcessor.from_pretrained(str(path), trust_remote_code=True)
        self.model = tf.AutoModelForCausalLM.from_pretrained(str(path), trust_remote_code=True).to(self.device).eval()

    def detect(self, image: np.ndarray, text: str) -> list[Detection]:
        from PIL import Image

        pil = Image.fromarray(image)
        inputs = self.processor(text=self.TASK + text, images=pil, return_tensors="pt").to(self.device)
        with self.torch.no_grad():
            ids = self.model.generate(
                input_ids=inputs["input_ids"], pixel_values=inputs["pixel_values"], max_new_tokens=1024, num_beams=3
            )
        raw = self.processor.batch_decode(ids, skip_special_tokens=False)[0]
        parsed = self.processor.post_process_generation(raw, task=self.TASK, image_size=pil.size)[self.TASK]
        return [
            Detection(tuple(map(float, b)), 1.0, label)
            for b, label in zip(parsed.get("bboxes", []), parsed.get("bboxes_labels", []), strict=False)
        ]


class Sam2Segmenter:
    """Box-prompted segmentation with SAM 2 (``sam2`` package from facebookresearch/sam2)."""

    def __init__(self, checkpoint=None, config: str = "configs/sam2.1/sam2.1_hiera_l.yaml", device: str | None = None):
        ckpt = weights_path("LOCOMAN_SAM2_CHECKPOINT", checkpoint, "SAM 2", "models")
        torch = require("torch", "models", "SAM 2")
        build = require("sam2.build_sam", "models", "SAM 2 (pip install the facebookresearch/sam2 repository)")
        predictor = require("sam2.sam2_image_predictor", "models", "SAM 2")
        self.predictor = predictor.SAM2ImagePredictor(
            build.build_sam2(config, str(ckpt), device=_device(device, torch))
        )

    def segment(self, image: np.ndarray, box) -> np.ndarray:
        self.predictor.set_image(image)
        masks, scores, _ = self.predictor.predict(box=np.asarray(box, float)[None], multimask_output=False)
        return np.asarray(masks[0], bool)


class Metric3DDepth:
    """Zero-shot metric depth with Metric3D v2 (ViT), loaded from a local clone through ``torch.hub``.

    Metric3D predicts depth for a canonical focal length of 1000 px at its input resolution; the prediction is
    rescaled by ``fx * s / 1000`` with ``s`` the resize factor, as its README describes."""

    INPUT = (616, 1064)  # (H, W) for the ViT models
    MEAN = np.array([123.675, 116.28, 103.53])
    STD = np.array([58.395, 57.12, 57.375])

    def __init__(self, repo=None, checkpoint=None, variant: str = "metric3d_vit_small", device: str | None = None):
        repo_dir = weights_path("LOCOMAN_METRIC3D_REPO", repo, "Metric3D (code)", "models")
        ckpt = weights_path("LOCOMAN_METRIC3D_CHECKPOINT", checkpoint, "Metric3D", "models")
        torch = require("torch", "models", "Metric3D")
        self.torch, self.device = torch, _device(device, torch)
        model = torch.hub.load(str(repo_dir), variant, source="local", pretrain=False)
        state = torch.load(str(ckpt), map_location="cpu")
        model.load_state_dict(state.get("model_state_dict", state), strict=False)
        self.model = model.to(self.device).eval()

    def estimate(self, image: np.ndarray, fx: float) -> np.ndarray:
        import cv2

        torch = self.torch
        h, w = image.shape[:2]
        s = min(self.INPUT[0] / h, self.INPUT[1] / w)
        rgb = cv2.resize(image, (int(w * s), int(h * s)), interpolation=cv2.INTER_LINEAR)
        ph, pw = self.INPUT[0] - rgb.shape[0], self.INPUT[1] - rgb.shape[1]
        top, left = ph // 2, pw // 2
        rgb = cv2.copyMakeBorder(rgb, top, ph - top, left, pw - left, cv2.BORDER_CONSTANT, value=self.MEAN.tolist())
        x = torch.from_numpy(((rgb - self.MEAN) / self.STD).transpose(2, 0, 1)).float()[None].to(self.device)
        with torch.no_grad():
            depth, _, _ = self.model.inference({"input": x})
        depth = depth[0, 0, top : top + int(h * s), left : left + int(w * s)].cpu().numpy()
        depth = cv2.resize(depth, (w, h), interpolation=cv2.INTER_LINEAR)
        return depth * (fx * s / 1000.0)


class Dinov2Matcher:
    """Semantic correspondences from DINOv2 patch features (transformers ``AutoModel``): for each query pixel,
    the top-N patches of image b's mask by cosine similarity of the features (GeoAware-SC adds geometry-aware
    features on top of the same backbone; use its features by passing ``feature_fn``)."""

    def __init__(self, weights=None, device: str | None = None, size: int = 518, feature_fn=None):
        path = weights_path("LOCOMAN_DINOV2_WEIGHTS", weights, "DINOv2", "models")
        torch = require("torch", "models", "DINOv2")
        tf = require("transformers", "models", "DINOv2")
        self.torch, self.device, self.size = torch, _device(device, torch), size
        self.model = tf.AutoModel.from_pretrained(str(path)).to(self.device).eval()
        self.feature_fn = feature_fn

    def _features(self, image: np.ndarray) -> np.ndarray:
        import cv2

        if self.feature_fn is not None:
            return self.feature_fn(image)
        torch = self.torch
        x = cv2.resize(image, (self.size, self.size)).astype(np.float32) / 255.0
        x = (x - [0.485, 0.456, 0.406]) / [0.229, 0.224, 0.225]
        t = torch.from_numpy(x.transpose(2, 0, 1)).float()[None].to(self.device)
        with torch.no_grad():
            tokens = self.model(pixel_values=t).last_hidden_state[0, 1:]  # drop the CLS token
        g = self.size // 14
        f = tokens.reshape(g, g, -1).cpu().numpy()
        return f / np.linalg.norm(f, axis=-1, keepdims=True)

    def match(self, image_a, mask_a, image_b, mask_b, query_uv, top_n: int):
        fa, fb = self._features(image_a), self._features(image_b)
        ga, gb = fa.shape[0], fb.shape[0]
        ha, wa = image_a.shape[:2]
        hb, wb = image_b.shape[:2]
        qa = np.clip((np.asarray(query_uv) * [ga / wa, ga / ha]).astype(int), 0, ga - 1)
        ys, xs = np.nonzero(mask_b)
        cells = np.unique(np.stack([ys * gb // hb, xs * gb // wb], axis=1), axis=0)
        sims = fa[qa[:, 1], qa[:, 0]] @ fb[cells[:, 0], cells[:, 1]].T  # (Q, C)
        idx = np.argsort(-sims, axis=1)[:, :top_n]
        uv = (cells[idx][..., ::-1] + 0.5) * [wb / gb, hb / gb]
        return uv, np.take_along_axis(sims, idx, axis=1)


class WhamPose:
    """3D human pose with WHAM, run through its ``demo.py`` on a one-frame video (WHAM is a video model); the
    COCO and foot joints are regressed from the SMPL vertices in the camera frame with WHAM's regressors."""

    COCO = (
        "nose",
        "left_eye",
        "right_eye",
        "left_ear",
        "right_ear",
        "left_shoulder",
        "right_shoulder",
        "left_elbow",
        "right_elbow",
        "left_wrist",
        "right_wrist",
        "left_hip",
        "right_hip",
        "left_knee",
        "right_knee",
        "left_ankle",
        "right_ankle",
    )

    def __init__(self, root=None, focal: float | None = None):
        self.root = weights_path("LOCOMAN_WHAM_ROOT", root, "WHAM", "models")
        if not (self.root / "demo.py").is_file():
            raise BackendUnavailable(f"{self.root} is not a WHAM clone (no demo.py)")
        self.focal = focal

    def estimate(self, image: np.ndarray) -> HumanPose:
        import imageio.v3 as iio
        import joblib

        with tempfile.TemporaryDirectory() as tmp:
            video = Path(tmp) / "frame.mp4"
            iio.imwrite(video, np.stack([image] * 2), fps=30)
            cmd = [
                sys.executable,
                "demo.py",
                "--video",
                str(video),
                "--output_pth",
                tmp,
                "--estimate_local_only",
                "--save_pkl",
            ]
            run = subprocess.run(cmd, cwd=self.root, capture_output=True, text=True, env={**os.environ})
            if run.returncode != 0:
                raise RuntimeError(f"WHAM failed (exit {run.returncode}): {run.stderr[-2000:]}")
            results = joblib.load(Path(tmp) / "frame" / "wham_output.pkl")
        if not results:
            raise RuntimeError("WHAM found no person in the image")
        subject = results[sorted(results)[0]]
        verts = np.asarray(subject["verts"][0])  # (6890, 3), camera frame [m]
        body = self.root / "dataset" / "body_models"
        joints = np.load(body / "J_regressor_coco.npy") @ verts  # (17, 3)
        h, w = image.shape[:2]
        f = self.focal or float(np.hypot(h, w))
        uv = joints[:, :2] / joints[:, 2:] * f + [w / 2, h / 2]
        return HumanPose(self.COCO, uv, joints, np.ones(len(self.COCO)))
