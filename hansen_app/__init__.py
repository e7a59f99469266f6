"""Dashboard support code: settings from widgets and URLs, cached core calls, figures.

Kept apart from :mod:`hansen_core`, which never imports streamlit or plotly.
"""
