"""Search over simulator clones: exhaustive, greedy, tiered and beam search (planner.py has the
definitions and their simulation counts), on a local process pool or Ray, and the gait baseline."""
from snake_planner_node.core.search.gait import best_direction_gait
from snake_planner_node.core.search.backend import Cancelled
from snake_planner_node.core.search.backends import make_backend
from snake_planner_node.core.search.inline import InlineBackend
from snake_planner_node.core.search.local_pool import LocalPool
from snake_planner_node.core.search.ray_pool import RayPool
from snake_planner_node.core.search.planner import Planner, plan, tree_size
from snake_planner_node.core.search.result import RESULT_SCHEMA, SearchResult
from snake_planner_node.core.search.root import SearchRoot, search_root
from snake_planner_node.core.search.settings import BACKENDS, REMOTE_BACKENDS, SEARCHES, TREE_SEARCHES, SearchError, SearchSettings
from snake_planner_node.core.search.tasks import SAMPLE_COLUMNS

__all__ = ["best_direction_gait", "Cancelled", "InlineBackend", "LocalPool", "RayPool", "make_backend", "RESULT_SCHEMA", "Planner",
           "SearchResult", "plan", "tree_size", "SearchRoot", "search_root", "BACKENDS", "REMOTE_BACKENDS",
           "SEARCHES", "TREE_SEARCHES", "SearchError", "SearchSettings", "SAMPLE_COLUMNS"]
