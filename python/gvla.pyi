# SPDX-License-Identifier: Apache-2.0
"""Type stubs of the gvla extension module (python/gvla_module.cpp).

Units and frames follow the C++ headers: metres, pixel-centre pixel coordinates (pixel
(x, y) covers [x - 0.5, x + 0.5)), the camera optical frame (x right, y down, z forward),
4x4 transforms named T_target_source. Array arguments are read in place and must already
have the stated dtype (native byte order) and a positive-stride layout (see the README's
Python section); results are new arrays that own their memory.

An `int` argument takes any Python integer (numpy integers too; not a bool or a float, which
are a TypeError); one outside the C++ parameter's range (a count below 0, a C int beyond
2**31 - 1, ...) is a ValueError naming the argument and the range. A `str` argument of the text
protocols also takes UTF-8 bytes; a str with a lone surrogate (no UTF-8 form) is a ValueError.
"""
import os
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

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
    # Read-only: a camera is made whole by its constructor (a new one for other values).
    @property
    def fx(self) -> float: ...
    @property
    def fy(self) -> float: ...
    @property
    def cx(self) -> float: ...
    @property
    def cy(self) -> float: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def K(self) -> F64: ...  # (3, 3)
    @property
    def T_world_camera(self) -> F64: ...  # (4, 4)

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

def candidates_from_graspnet(rows: np.ndarray, T_world_frame: Optional[F64] = None, *,
                             reorthonormalise_max: float = 1e-3) -> GraspCandidates: ...
def candidates_from_poses(poses: F64, widths: F64, scores: Optional[F64] = None, *,
                          convention: str = "contact_graspnet", tcp_offset_m: float = 0.1034) -> GraspCandidates: ...

class FilterResult:
    reasons: List[str]
    accepted: U32
    counts: Dict[str, int]
    occlusion: npt.NDArray[np.uint64]  # (N, 4): samples, occluded, unobserved, outside
    occluded_fraction: F64
    non_finite_scene_points: int
    non_finite_object_points: int

def filter_grasps(candidates: GraspCandidates, scene: F32, object: F32, *, min_points: int = 1,
                  min_object_points: int = 1, on_invalid: str = "reject", cell_m: float = 0.0,
                  gripper: Optional[Dict[str, float]] = None, depth: Optional[np.ndarray] = None,
                  camera: Optional[Camera] = None, depth_scale: Optional[float] = None, occlusion: str = "off",
                  occlusion_margin_m: float = 0.01, occlusion_max_fraction: float = 0.05,
                  occlusion_spacing_m: float = 0.005) -> FilterResult: ...
def panda_gripper() -> Dict[str, float]: ...
def object_centre(points: F64) -> Tuple[float, float, float]: ...
def select_nearest_centre(candidates: GraspCandidates, filtered: FilterResult, centre: Union[np.ndarray, Sequence[float]], *,
                          score_weight_m: float = 0.0, cone_axis: Optional[np.ndarray] = None,
                          cone_half_angle_rad: float = ...) -> Dict[str, float]: ...

def synthetic_scene(kind: str = "tabletop", *, width: int = 640, height: int = 480,
                    seed: int = 42) -> Dict[str, Any]: ...

def run_pipeline(rgb: npt.NDArray[np.uint8], depth: np.ndarray, camera: Camera, instruction: str, *,
                 segmenter: Any = None, llm: Any = None, proposer: Any = None, retriever: Any = None,
                 refiner: Any = None, locator: Any = None, predictor: Any = None,
                 depth_scale: Optional[float] = None, workspace_lo: Optional[np.ndarray] = None,
                 workspace_hi: Optional[np.ndarray] = None, concurrent_branches: bool = False,
                 gripper: Optional[Dict[str, float]] = None, knowledge_k: Optional[int] = None,
                 learn: bool = False, refine_iterations: Optional[int] = None, zoom: bool = False,
                 multimask: bool = False, occlusion: Optional[str] = None) -> Dict[str, Any]:
    """The whole pipeline with Python backends (None = gvla's embedded default):
    segmenter.segment(rgb, query) -> segments [, .resegment(rgb, query, clicks, previous_mask)];
    or locator.locate_objects(rgb, instruction) -> ASM text | [dict(label, points_n, ...)] with
    predictor.predict(frame, prompt) -> (masks, scores) (SAM's names; None: region growing);
    refiner.refine(rgb, query, segment, history) -> dict(clicks, done) | clicks | None;
    llm.complete(messages, options) -> str | dict(text, reasoning);
    retriever.retrieve(query, k) -> [item dict + score], retriever.add(item) -> dict(id, action);
    proposer.propose(query) -> (poses (N, 4, 4), widths, scores) | rows (N, 17), in
    proposer.convention ('canonical' | 'graspnet' | 'contact_graspnet') and proposer.frame
    ('world' | 'camera'). A backend's exception is the report's failure (a gvla.Error keeps
    its code); so is a key the answer dicts do not know (a misspelt key is never dropped;
    dict(text, reasoning) may also carry finish and usage). occlusion: 'reject_above_fraction' (default) | 'count_only' | 'off'."""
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
# The forms: max_points >= 1 (paths); max_objects >= 1 and 1 <= min_points <= max_points
# (object answers); else a ValueError naming them, in the grammars, schemas and parsers alike.
def path_gbnf(*, max_points: int = 20, max_action_run: int = 3, reasoning: bool = False) -> str: ...
def path_json_gbnf(*, max_points: int = 20, max_action_run: int = 3) -> str: ...
def path_json_schema(*, max_points: int = 20, max_action_run: int = 3) -> str: ...
def asm_gbnf(*, max_objects: int = 64, min_points: int = 3, max_points: int = 63, reasoning: bool = False) -> str: ...
def asm_json_gbnf(*, max_objects: int = 64, min_points: int = 3, max_points: int = 63) -> str: ...
def asm_json_schema(*, max_objects: int = 64, min_points: int = 3, max_points: int = 63) -> str: ...

# ----- The knowledge bank (python/bind_services.cpp) ---------------------------------------
# A knowledge item is a dict: id, title, description, content, outcome 'success' | 'failure',
# source_task, tags [str], created_unix_ms, revision, embedding (D,) float32 (empty when not
# given / not returned); only title and content are required by add, an unknown key is a
# ValueError. Retrieved items also carry 'score' (the cosine).

class KnowledgeBank:
    """The bank's retrieve(query, k) and add(item) are the Python retriever protocol."""
    def __init__(self, path: Optional[Union[str, "os.PathLike[str]"]] = None, *, embed: str = "source_task", dedup: str = "off",
                 dedup_threshold: float = 0.95, dimension: int = 384, unigram_weight: float = 1.0,
                 bigram_weight: float = 0.7, char_ngram: int = 3, char_weight: float = 0.35, seed: int = 0,
                 max_title_bytes: int = 512, max_description_bytes: int = 4096, max_content_bytes: int = 16384,
                 max_task_bytes: int = 16384, max_tags: int = 64, max_tag_bytes: int = 128, max_id_bytes: int = 128,
                 sync: str = "each_write", store_embeddings: bool = True, strict: bool = False,
                 max_line_bytes: int = 1 << 22, max_file_bytes: int = 1 << 32, max_depth: int = 4) -> None: ...
    def add(self, item: Dict[str, Any]) -> Dict[str, str]: ...          # dict(id, action)
    def add_batch(self, items: List[Dict[str, Any]]) -> List[Dict[str, str]]: ...
    def retrieve(self, query: str, k: int) -> List[Dict[str, Any]]: ...
    def retrieve_by_vector(self, query: F32, k: int) -> List[Dict[str, Any]]: ...
    def embed(self, text: str) -> F32: ...
    def find(self, id: str) -> Optional[Dict[str, Any]]: ...
    def __contains__(self, id: str) -> bool: ...
    def items(self) -> List[Dict[str, Any]]: ...
    def __len__(self) -> int: ...
    def stats(self) -> Dict[str, Any]: ...      # items, successes, failures, dimension, persistent
    def settings(self) -> Dict[str, Any]: ...
    @property
    def path(self) -> Optional[str]: ...
    @property
    def load_report(self) -> Dict[str, Any]: ...  # lines, torn_tail, issues [error dicts]
    @property
    def closed(self) -> bool: ...
    def close(self) -> None: ...
    def __enter__(self) -> "KnowledgeBank": ...
    def __exit__(self, *args: Any) -> None: ...

# ----- The HTTP clients (python/bind_services.cpp; when built with gvla::http) -------------
# The HTTP settings (keywords of OpenAIChat, OpenAIEmbedder and OpenAIVisionLocator; the
# defaults of http_client_settings): model="", chat_path="/v1/chat/completions",
# embeddings_path="/v1/embeddings", api_key_env="OPENAI_API_KEY", dialect="llama_cpp" | "vllm" |
# "openai", connect_timeout_s=5.0, read_timeout_s=300.0, write_timeout_s=30.0, max_attempts=4,
# backoff_initial_s=0.5, backoff_max_s=8.0, retry_after_max_s=30.0, call_timeout_s=600.0,
# max_response_header_bytes=100 KiB, max_response_body_bytes=16 MiB, extra_headers={},
# tls_verify_peer=True, tls_ca_file="" (https://: the system's trust store, or this PEM file).

class OpenAIChat:
    """complete(messages, options) is the Python LLM protocol (run_pipeline's llm=)."""
    def __init__(self, base_url: str, *, api_key: Optional[str] = None, **settings: Any) -> None: ...
    def complete(self, messages: List[Dict[str, str]],
                 options: Optional[Dict[str, Any]] = None) -> Dict[str, Any]: ...  # text, reasoning, finish, usage
    def settings(self) -> Dict[str, Any]: ...
    @property
    def base_url(self) -> str: ...
    @property
    def model(self) -> str: ...

class OpenAIEmbedder:
    def __init__(self, base_url: str, *, dimension: int = 0, api_key: Optional[str] = None, **settings: Any) -> None: ...
    def embed(self, text: str) -> F32: ...
    @property
    def dimension(self) -> int: ...
    def settings(self) -> Dict[str, Any]: ...

class OpenAIVisionLocator:
    """Settings: the HTTP ones, and system_prompt="", objects_template=default_asm_template,
    point_template, coordinates="unit" | "grid_1000", min_points=1, strict=False, reasoning=False,
    constraint="none" | "gbnf" | "json_schema", temperature=0.0, max_tokens=None, seed=None,
    max_answer_attempts=3, feedback_retry=True, max_image_side=1536, image_detail=""."""
    def __init__(self, base_url: str, *, api_key: Optional[str] = None, **settings: Any) -> None: ...
    def locate_objects(self, rgb: npt.NDArray[np.uint8], instruction: str) -> Dict[str, Any]: ...  # objects, warnings, texts
    def locate(self, rgb: npt.NDArray[np.uint8], query: str) -> F64: ...   # (K, 2) normalised
    def ask(self, rgb: npt.NDArray[np.uint8], quest: str, template: Optional[str] = None) -> Dict[str, Any]: ...
    def settings(self) -> Dict[str, Any]: ...

# ----- Frames, files, trajectory assembly, demonstrations, tapes (python/bind_io.cpp) -----
# Paths are str or os.PathLike. Every gvla error raises its category's subclass with the C++
# code; a dict argument with an unknown key is a ValueError, a value of the wrong type a TypeError.

U8 = npt.NDArray[np.uint8]
PathLike = Any  # str | os.PathLike[str]

def load_frame(camera_json: PathLike, *, depth: Optional[PathLike] = None, rgb: Optional[PathLike] = None,
               labels: Optional[PathLike] = None, occlusion_margin_m: Optional[float] = None) -> Dict[str, Any]:
    """The frame a camera JSON names (io/frame.hpp keys depth_npy / depth_bin / depth_png / depth,
    color, seg; depth / rgb / labels replace them), colour registered onto the depth grid:
    dict(camera: Camera, depth_scale: float | None, has_T_world_camera: bool, depth (H, W) float32
    metres (0 or NaN = invalid: 0 from integer depth, NaN kept as a .npy / raw file holds it), rgb (H, W, 3) uint8, rgb_valid (H, W) uint8, labels (H, W) uint8 | None,
    registration 'none' | 'same_grid' | 'scaled' | 'registered', colour_intrinsics dict | None,
    T_colour_depth (4, 4), colour_unseen: int, notes: [str], files: [str]).
    CoreError io_error / bad_format / shape_mismatch / invalid_argument / too_large / invalid_settings."""
def read_camera_json(path: PathLike) -> Dict[str, Any]:
    """dict(camera: Camera, depth_scale: float | None, has_T_world_camera: bool)."""
def read_depth(path: PathLike, *, depth_scale: Optional[float] = None, width: Optional[int] = None,
               height: Optional[int] = None) -> F32:
    """(H, W) float32 metres from .npy ('<f4' metres, '<u2' units * (1 / depth_scale)), .png (16-bit
    units * (1 / depth_scale), the uint16 back-projection's product) or .bin / .raw (float32, width
    and height required). Values as stored."""
def read_graspnet_file(path: PathLike) -> F64:
    """GraspNet rows, (N, 17) float64 (.npy by the extension, else CSV with an optional header);
    for candidates_from_graspnet. GraspError bad_row (index = row), CoreError bad_format."""
def read_ply(path: PathLike) -> Tuple[F32, Optional[U8]]:
    """A PLY cloud (ASCII or binary little-endian): (points (N, 3) float32, rgb (N, 3) uint8 | None)."""
def write_ply(path: PathLike, points: F32, rgb: Optional[U8] = None, *, binary: bool = True) -> None: ...
def read_candidates_json(path: PathLike) -> Dict[str, Any]:
    """A candidates JSON, poses as written: dict(poses (N, 4, 4) float64, widths, scores, depths
    (N,) float64, convention 'graspnet' | 'contact_graspnet' | 'canonical' | None, frame 'camera' |
    'world' | None); for candidates_from_poses. CoreError bad_format (index = candidate) / too_large."""

def assemble_trajectory(path: List[Dict[str, Any]], T_world_grasp: Optional[F64], width_m: float = 0.0, *,
                        pre_grasp_backoff_m: float = 0.10, orientation: str = "hold",
                        start_orientation: Tuple[float, float, float, float] = (0.0, 1.0, 0.0, 0.0),
                        carry_offset: bool = True, start_open: bool = True) -> List[Dict[str, Any]]:
    """The report's 'path' shape in (kind 'point' with p_world, or 'action' with action
    'Open Gripper' | 'Close Gripper' | 'Grasp'), the canonical grasp (None: a path without Grasp);
    waypoints out as the report's 'trajectory': dict(kind 'path' | 'pre_grasp' | 'grasp' | 'close'
    | 'open', p_world (x, y, z), q_world_tcp (w, x, y, z), gripper_closed). start_orientation is
    (w, x, y, z), top-down by default. TrajectoryError empty_path / bad_path (index = step) /
    bad_grasp / invalid_settings."""
def validate_trajectory(waypoints: List[Dict[str, Any]], start_open: bool = True) -> None:
    """TrajectoryError invalid_trajectory (index = waypoint) for a NaN, a non-unit quaternion or a
    gripper change at a waypoint that does not ask for it."""
def describe_trajectory(waypoints: List[Dict[str, Any]]) -> str: ...

# A demonstration dict: id: str, instruction: str (required), camera: Camera (required),
# objects: [dict(label, role, points_px (K, 2) float64, points_world (K, 3) float64)],
# waypoints: [waypoint dicts as above], outcome 'success' | 'failure' | 'unknown',
# outcome_reason: str, seed: int | None.
def save_demonstration(path: PathLike, demonstration: Dict[str, Any]) -> None: ...
def load_demonstration(path: PathLike) -> Dict[str, Any]:
    """CoreError io_error / too_large / bad_format (offset, or index = waypoint / object)."""
def load_dataset(dir: PathLike) -> List[Dict[str, Any]]: ...

class DatasetWriter:
    """index.json + episode_NNNNNN.json, safe across threads and processes; each add is
    complete (fsynced, indexed) when it returns, so there is nothing to close."""
    def __init__(self, dir: PathLike) -> None: ...
    def add(self, demonstration: Dict[str, Any]) -> str: ...   # the episode's file name
    def __len__(self) -> int: ...

class Tape:
    """A record/replay tape (JSON Lines), shared by the backends made from it."""
    path: str
    @staticmethod
    def load(path: PathLike) -> Tape: ...   # CoreError io_error / bad_format (index = line)
    @staticmethod
    def record(path: PathLike) -> Tape: ...
    @staticmethod
    def in_memory() -> Tape: ...
    def __len__(self) -> int: ...

def read_tape(path: PathLike) -> List[Dict[str, Any]]:
    """The records: dict(v, kind, key, request, response | error, line)."""

# Backends for run_pipeline over a tape (a Tape, or for the replaying ones a path). A request that
# was not recorded (or asked more often than recorded) is BackendError not_recorded; a recorded
# error replays as that error.
class ReplayingLLM:
    def __init__(self, tape: Any) -> None: ...
    def complete(self, messages: List[Dict[str, str]], options: Optional[Dict[str, Any]] = None) -> Dict[str, Any]:
        """options: temperature, max_tokens, stop, seed, constraint ('none', or
        {'kind': 'gbnf' | 'json_schema', 'text': ...}); dict(text, reasoning, finish,
        prompt_tokens, completion_tokens)."""
class ReplayingSegmenter:
    def __init__(self, tape: Any) -> None: ...
    def segment(self, rgb: U8, query: str) -> List[Dict[str, Any]]:
        """[dict(label, mask (H, W) uint8 0 / 255, role, score)]"""
class ReplayingProposer:
    def __init__(self, tape: Any) -> None: ...
    def propose(self, query: Dict[str, Any]) -> Tuple[F64, F64, F64]:
        """run_pipeline's query dict -> (poses (N, 4, 4) canonical world, widths, scores)."""
class ReplayingLocator:
    def __init__(self, tape: Any) -> None: ...
    def locate_objects(self, rgb: U8, instruction: str) -> Dict[str, Any]:
        """dict(objects [dict(label, role, points_n (K, 2), negatives_n (J, 2))], warnings, texts)."""
# gvla's built-in template LLM, colour segmenter and antipodal proposer, recording every call
# to a recording Tape (Tape.record / Tape.in_memory).
class RecordingLLM(ReplayingLLM): ...
class RecordingSegmenter(ReplayingSegmenter): ...
class RecordingProposer(ReplayingProposer): ...
