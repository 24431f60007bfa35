"""skyaware-sched planner: ``streamlit run app/streamlit_app.py`` (``make app``).

Pages (sidebar): Tonight (the optimised queue), Target explorer, Feasibility (a semester),
Tables (the shipped contamination-error tables), Audit (RV epochs already taken). The app
calls the package; every number comes from ``skyaware_sched``. See docs/app.md.
"""
from __future__ import annotations

import sys
from pathlib import Path

import streamlit as st

sys.path.insert(0, str(Path(__file__).resolve().parent))

st.set_page_config(page_title="skyaware-sched planner", page_icon=":material/wb_twilight:",
                   layout="wide")

from skyaware_app import common  # noqa: E402

page, inputs = common.sidebar()

if page == "Tonight":
    from skyaware_app import tonight as module
elif page == "Target explorer":
    from skyaware_app import explorer as module
elif page == "Feasibility":
    from skyaware_app import feasibility as module
elif page == "Tables":
    from skyaware_app import tables_page as module
else:
    from skyaware_app import audit as module

module.render(inputs)
