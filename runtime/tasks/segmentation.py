"""Segmentation, at f_clip (2.5 Hz): the latest camera image -> the cost image slot.

The backend is CLIPSeg (the paper) or, in simulation only and only when configured, the oracle
segmenter. The cost image is stamped with the odometry pose at capture, so the scorers can project
candidates expressed in a later base frame into the image that was actually seen. The keep-out
classes' pixels are put on the ground and remembered here (`semnav.selection.keepout`); the
remembered cells travel with the cost image.

A segmenter slower than f_clip (CLIPSeg on a small CPU) cannot keep the configured rate: the rate
keeper (`runtime/ratekeeper.py`) then starts the next frame as soon as one is done, so the task runs
as fast as the segmenter allows, and its status says so (the keeper's `rate_hz` configured,
`achieved_hz`, `step_ms_p50`, `max_hz`, `keeps_rate`), with a warning when it falls behind. The
keeper is the one record of the step's time: this task measures none of its own.
"""

from __future__ import annotations

from typing import Any

from runtime.slots import SlotBoard
from runtime.state import CostImage, PoseHistory
from runtime.task import Task
from semnav.camera import CameraModel
from semnav.config.schema import RootConfig
from semnav.geometry import Pose2D
from semnav.perception.segmenter import Segmenter
from semnav.selection.ground_memory import GroundMemory
from semnav.selection.keepout import KeepOutTracker


class SegmentationTask(Task):
    name = "segmentation"
    heavy = True

    def __init__(
        self,
        cfg: RootConfig,
        board: SlotBoard,
        segmenter: Segmenter,
        poses: PoseHistory | None = None,
    ):
        super().__init__(rate_hz=cfg.rates.tasks.segmentation_hz, latency_s=cfg.latency.segmentation_s)
        self.poses = poses  # odometry by stamp: the image is projected from the pose it was taken at
        self.board = board
        self.segmenter = segmenter
        self._image_seq = 0
        self.frames = 0
        self.keep_out_cells = 0
        self.keep_out_frames = 0
        self.backend = segmenter.backend_name
        self.keep_out = KeepOutTracker(CameraModel.from_config(cfg.camera), cfg.selection)
        sel = cfg.selection
        self.ground = (
            GroundMemory(CameraModel.from_config(cfg.camera), sel) if sel.ground_memory_s > 0 else None
        )
        self.terrain_placement = sel.terrain_placement
        self.ground_cells = 0
        self.log.info("segmenter", backend=self.backend)

    def snapshot(self, now: float) -> Any:
        cam = self.board["camera"].latest()
        odom = self.board["odom"].value
        if cam is None or odom is None or cam.seq == self._image_seq:
            return None  # nothing new to segment
        self._image_seq = cam.seq
        gt = self.board["gt_classes"].value
        gt_arr = gt.classes if gt is not None else None
        at = self.poses.at(cam.value.stamp_s) if self.poses is not None else None
        elev = self.board["elevation"].value if self.ground is not None and self.terrain_placement else None
        return cam.value.rgb, gt_arr, at or Pose2D(odom.x_m, odom.y_m, odom.yaw_rad), cam.seq, elev

    def compute(self, inputs: Any, now: float) -> Any:
        if inputs is None:
            return None
        rgb, gt, pose, seq, elev = inputs
        res = self.segmenter.segment(rgb, gt)
        cells = self.keep_out.update(res.probs, res.class_names, pose, now)
        ground = None
        if self.ground is not None:
            ground = self.ground.update(res.cost_image, pose, now, elev.terrain if elev is not None else None)
        return CostImage(res.cost_image, pose, now, res.backend_name, seq, cells, ground)

    def publish(self, outputs: Any, now: float) -> None:
        if outputs is None:
            return
        self.frames += 1
        self.keep_out_cells = len(outputs.keep_out)
        self.keep_out_frames += self.keep_out_cells > 0
        self.ground_cells = 0 if outputs.ground is None else len(outputs.ground)
        # Stamp at publish time (the modelled/measured latency after capture).
        self.board["cost_image"].write(outputs)

    def status(self) -> dict[str, Any]:
        return {
            "backend": self.backend,
            "frames": self.frames,
            "keep_out_cells": self.keep_out_cells,  # remembered after the latest frame
            "keep_out_frames": self.keep_out_frames,  # frames after which any were remembered
            "ground_cells": self.ground_cells,  # the ground cost memory's cells after the latest frame
        }
