"""Search over simulator clones: exhaustive, greedy, tiered and beam search (planner.py has the
definitions and their simulation counts), on a local process pool or Ray, and the gait baseline."""
from snake_planner_node.core.search.backends import Cancelled, InlineBackend, LocalPool, RayPool, make_backend
from snake_planner_node.core.search.planner import Planner, plan, tree_size
from snake_planner_node.core.search.result import RESULT_SCHEMA, SearchResult
from snake_planner_node.core.search.root import SearchRoot, search_root
from snake_planner_node.core.search.settings import BACKENDS, REMOTE_BACKENDS, SEARCHES, TREE_SEARCHES, SearchError, SearchSettings
from snake_planner_node.core.search.tree import SAMPLE_COLUMNS

__all__ = ["Cancelled", "InlineBackend", "LocalPool", "RayPool", "make_backend", "RESULT_SCHEMA", "Planner",
           "SearchResult", "plan", "tree_size", "SearchRoot", "search_root", "BACKENDS", "REMOTE_BACKENDS",
           "SEARCHES", "TREE_SEARCHES", "SearchError", "SearchSettings", "SAMPLE_COLUMNS"]
