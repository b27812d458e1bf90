# SPDX-License-Identifier: Apache-2.0
"""Type stubs of the gvla extension module (python/gvla_module.cpp).

Units and frames follow the C++ headers: metres, pixel-centre pixel coordinates (pixel
(x, y) covers [x - 0.5, x + 0.5)), the camera optical frame (x right, y down, z forward),
4x4 transforms named T_target_source. Array arguments are read in place and must already
have the stated dtype (native byte order) and a positive-stride layout (see the README's
Python section); results are new arrays that own their memory.
"""
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
import numpy.typing as npt

F32 = npt.NDArray[np.float32]
F64 = npt.NDArray[np.float64]
U32 = npt.NDArray[np.uint32]

class Error(Exception):
    category: str      # "gvla.core", "gvla.parse", ...
    code: int          # the error enum's value
    code_name: str     # the enumerator, e.g. "invalid_argument"
    message: str
    offset: Optional[int]  # byte offset into a parsed text
    index: Optional[int]   # the offending element (row, candidate, point)

class CoreError(Error): ...
class ParseError(Error): ...
class PlanningError(Error): ...
class PerceptionError(Error): ...
class GraspError(Error): ...
class KnowledgeError(Error): ...
class BackendError(Error): ...
class PipelineError(Error): ...
class TrajectoryError(Error): ...
class CollisionError(Error): ...

class Camera:
    def __init__(self, fx: float, fy: float, cx: float, cy: float, width: int, height: int,
                 T_world_camera: Optional[F64] = None) -> None: ...
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    K: F64               # (3, 3)
    T_world_camera: F64  # (4, 4)

def backproject(depth: np.ndarray, camera: Camera, *, depth_scale: Optional[float] = None,
                mask: Optional[np.ndarray] = None, labels: Optional[np.ndarray] = None,
                label: Optional[int] = None, frame: str = "camera", organized: bool = False,
                min_depth: float = 0.0, max_depth: float = float("inf"), stride: int = 1,
                roi: Optional[Tuple[int, int, int, int]] = None,
                return_pixels: bool = False) -> F32 | Tuple[F32, U32]: ...
def lookup_points(depth: np.ndarray, camera: Camera, uv: F64, *, depth_scale: Optional[float] = None,
                  radius: int = 2, min_valid: int = 3, min_depth: float = 0.0,
                  max_depth: float = float("inf")) -> Tuple[F32, npt.NDArray[np.uint8]]: ...
def lookup_point(depth: np.ndarray, camera: Camera, u: float, v: float, *, depth_scale: Optional[float] = None,
                 radius: int = 2, min_valid: int = 3) -> Tuple[float, float, float]: ...
def sample_mask_points(depth: np.ndarray, mask: Optional[np.ndarray], camera: Camera, k: int = 3, *,
                       depth_scale: Optional[float] = None, labels: Optional[np.ndarray] = None,
                       label: Optional[int] = None, prefer_interior: bool = True, interior_margin: int = 2,
                       min_depth: float = 0.0, max_depth: float = float("inf"),
                       spread: str = "camera") -> npt.NDArray[np.int32]: ...
def crop_aabb(points: F32, lo: F64, hi: F64) -> U32: ...
def object_range(points: F32, margin: float = 0.0) -> Tuple[F64, F64]: ...
def object_oriented_range(points: F32, margin: float = 0.0, up: Optional[np.ndarray] = None) -> Dict[str, F64]: ...
def crop_obb(points: F32, T_frame_box: F64, half_extents: np.ndarray) -> U32: ...
def farthest_point_sampling(points: F32, k: int, start: int = 0) -> U32: ...

class KDTree:
    def __init__(self, points: F32, leaf_size: int = 10) -> None: ...
    size: int
    skipped: int
    def __len__(self) -> int: ...
    def knn(self, query: np.ndarray, k: int) -> Tuple[U32, F32]: ...
    def knn_batch(self, queries: F32, k: int) -> Tuple[U32, F32]: ...
    def radius(self, query: np.ndarray, r: float, sorted: bool = True) -> Tuple[U32, F32]: ...

class GraspCandidates:
    def __len__(self) -> int: ...
    poses: F64   # (N, 4, 4) T_world_grasp, canonical (x closing, z approach, origin at the TCP)
    widths: F64
    scores: F64
    def to_graspnet(self, depth_m: float = 0.02, height_m: float = 0.02) -> F64: ...
    def to_contact_graspnet(self, tcp_offset_m: float = 0.1034) -> F64: ...

def candidates_from_graspnet(rows: np.ndarray, T_world_frame: Optional[F64] = None) -> GraspCandidates: ...
def candidates_from_poses(poses: F64, widths: F64, scores: Optional[F64] = None, *,
                          convention: str = "contact_graspnet", tcp_offset_m: float = 0.1034) -> GraspCandidates: ...

class FilterResult:
    reasons: List[str]
    accepted: U32
    counts: Dict[str, int]
    non_finite_scene_points: int
    non_finite_object_points: int

def filter_grasps(candidates: GraspCandidates, scene: F32, object: F32, *, min_points: int = 1,
                  min_object_points: int = 1, on_invalid: str = "fail", cell_m: float = 0.0,
                  gripper: Optional[Dict[str, float]] = None) -> FilterResult: ...
def panda_gripper() -> Dict[str, float]: ...
def object_centre(points: F64) -> Tuple[float, float, float]: ...
def select_nearest_centre(candidates: GraspCandidates, filtered: FilterResult, centre: np.ndarray, *,
                          score_weight_m: float = 0.0, cone_axis: Optional[np.ndarray] = None,
                          cone_half_angle_rad: float = ...) -> Dict[str, float]: ...

def synthetic_scene(kind: str = "tabletop", *, width: int = 640, height: int = 480,
                    seed: int = 42) -> Dict[str, Any]: ...

def run_pipeline(rgb: npt.NDArray[np.uint8], depth: np.ndarray, camera: Camera, instruction: str, *,
                 segmenter: Any = None, llm: Any = None, proposer: Any = None, depth_scale: Optional[float] = None,
                 workspace_lo: Optional[np.ndarray] = None,
                 workspace_hi: Optional[np.ndarray] = None, concurrent_branches: bool = False,
                 gripper: Optional[Dict[str, float]] = None) -> Dict[str, Any]:
    """segmenter.segment(rgb, query) -> masks (None: gvla's colour segmenter);
    llm.complete(messages, options) -> str (None: gvla's template LLM);
    proposer.propose(query) -> (poses (N, 4, 4) canonical world, widths, scores) or None for
    gvla's antipodal proposer. A backend's exception is the report's failure."""
    ...

class ParseWarning:
    kind: str
    offset: int
    message: str

class PathStep:
    kind: str                          # "point" or "action"
    p_unit: Tuple[float, float, float]
    action: Optional[str]              # "Open Gripper", "Close Gripper", "Grasp"
    offset: int

class ParsedPath:
    steps: List[PathStep]
    warnings: List[ParseWarning]
    block: Tuple[int, int]
    points: F64

class AsmObject:
    label: str
    offset: int
    points_n: F64   # (K, 2), [0, 1], origin bottom-left
    def pixels(self, width: int, height: int) -> F64: ...

class AsmAnswer:
    objects: List[AsmObject]
    warnings: List[ParseWarning]
    block: Tuple[int, int]

class JudgeParse:
    status: str
    thoughts: str
    warnings: List[ParseWarning]

class ExtractedItem:
    title: str
    description: str
    content: str
    offset: int

class ExtractionParse:
    items: List[ExtractedItem]
    warnings: List[ParseWarning]

def parse_path(text: str, *, strict: bool = False, max_points: int = 20, max_action_run: int = 3,
               reasoning: bool = False, max_input_bytes: int = 1 << 20, max_items: int = 4096) -> ParsedPath: ...
def parse_path_json(text: str, *, strict: bool = False, max_points: int = 20, max_action_run: int = 3) -> ParsedPath: ...
def parse_asm_answer(text: str, *, coordinates: str = "unit", min_points: int = 1, strict: bool = False,
                     max_input_bytes: int = 1 << 20, max_items: int = 4096) -> AsmAnswer: ...
def parse_asm_json(text: str, *, coordinates: str = "unit", min_points: int = 1, strict: bool = False) -> AsmAnswer: ...
def parse_judge(text: str, *, max_input_bytes: int = 1 << 20, max_warnings: int = 256) -> JudgeParse: ...
def parse_extraction(text: str, max_items: int = 3, *, max_input_bytes: int = 1 << 20) -> ExtractionParse: ...
default_asm_template: str
def build_asm_prompt(quest: str, template: Optional[str] = None) -> str: ...
def build_agent_prompt(objects: List[Dict[str, Any]], workspace_lo: np.ndarray, workspace_hi: np.ndarray,
                       task: str, knowledge: str = "", *, decimals: int = 3, max_points_per_object: int = 8,
                       max_points: int = 20, turn: str = "system") -> List[Dict[str, str]]: ...
def judge_messages(task: str, scene_summary: str, trajectory: str) -> List[Dict[str, str]]: ...
def extraction_messages(task: str, scene_summary: str, trajectory: str, status: str, thoughts: str,
                        max_items: int = 3) -> List[Dict[str, str]]: ...
def path_gbnf(*, max_points: int = 20, max_action_run: int = 3, reasoning: bool = False) -> str: ...
def path_json_gbnf(*, max_points: int = 20, max_action_run: int = 3) -> str: ...
def path_json_schema(*, max_points: int = 20, max_action_run: int = 3) -> str: ...
def asm_gbnf(*, max_objects: int = 64, min_points: int = 3, max_points: int = 63, reasoning: bool = False) -> str: ...
def asm_json_gbnf(*, max_objects: int = 64, min_points: int = 3, max_points: int = 63) -> str: ...
def asm_json_schema(*, max_objects: int = 64, min_points: int = 3, max_points: int = 63) -> str: ...
