"""Monte Carlo fault campaigns: campaign files, draws, execution, a resumable store, local or
Dask runners, statistics."""

from .config import CampaignConfig, campaign_from_dict, load_campaign
from .context import prepare
from .draws import draw_run, scenario_for, simulator_for
from .execution import execute_chunk, run_one
from .runner import run_campaign
from .store import CampaignStore, chunk_ids
from .summary import roc_curve, summarise_campaign, write_summary

__all__ = ["CampaignConfig", "campaign_from_dict", "load_campaign", "CampaignStore", "draw_run",
           "scenario_for", "simulator_for", "execute_chunk", "run_one", "prepare", "chunk_ids",
           "run_campaign", "roc_curve", "summarise_campaign", "write_summary"]
