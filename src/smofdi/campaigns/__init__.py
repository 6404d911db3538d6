"""Monte Carlo fault campaigns: campaign files, a resumable runner, statistics."""

from .config import CampaignConfig, campaign_from_dict, load_campaign
from .runner import CampaignStore, draw_run, execute_chunk, prepare, run_campaign
from .summary import roc_curve, summarise_campaign, write_summary

__all__ = ["CampaignConfig", "campaign_from_dict", "load_campaign", "CampaignStore", "draw_run",
           "execute_chunk", "prepare", "run_campaign", "roc_curve", "summarise_campaign",
           "write_summary"]
