"""What ``calibrate`` does when a campaign stops: one translation of the campaign's errors to exit statuses.

Used by both ``calibrate`` methods (:mod:`barleydem.cli.calibrate`, :mod:`barleydem.cli.emulator`):
a campaign folder that cannot be used is a usage error (2); a plan over budget stops (3); a missing
engine, an unreachable scheduler or failed runs are errors (1), with the resume hint where it helps.
"""
from __future__ import annotations

import contextlib
import sys

import click

EXIT_STOPPED = 3


@contextlib.contextmanager
def campaign_guard(ex, before: str, root=None):
    """Run the body; exit as the module docstring says.  ``before`` names what a budget stop precedes;
    ``root`` is the campaign folder named when a file error (a full disk) stops it."""
    # imported here: the command modules import this one, and `--help` loads no campaign machinery
    from barleydem.campaign.campaign import CampaignAborted, CampaignError, StageFailed
    from barleydem.engines import EngineNotFound
    from barleydem.campaign.executors import ExecutorError
    from barleydem.calibration.plan import BudgetExceeded

    try:
        yield
    except CampaignError as exc:
        raise click.UsageError(str(exc)) from None
    except BudgetExceeded as exc:
        click.echo(f"stopped before {before}: {exc}", err=True)
        sys.exit(EXIT_STOPPED)
    except (EngineNotFound, ExecutorError) as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(1)
    except CampaignAborted as exc:
        click.echo(f"error: {exc}", err=True)
        if not isinstance(exc, StageFailed):
            click.echo("rerun the same command to resume (finished runs are kept); failed runs keep FAILED.json",
                       err=True)
        sys.exit(1)
    except OSError as exc:  # a full disk, a quota, a folder made read-only while running
        click.echo(f"error: {exc.filename or root}: {exc.strerror or exc}; finished runs are kept: once it is "
                   f"fixed, rerun the same command to resume", err=True)
        sys.exit(1)
    finally:
        getattr(ex, "shutdown", lambda: None)()
