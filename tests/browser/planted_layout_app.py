"""A page with each layout defect test_layout.py looks for, planted on purpose (its oracle).

Not part of the dashboard: ``test_layout.py`` serves it to show that every check can fail.
"""

import plotly.graph_objects as go
import streamlit as st
from plotly.subplots import make_subplots

st.set_page_config(layout="centered")
cols = st.columns([0.12, 0.12, 0.38, 0.38])
cols[0].metric("SNR", "∞ (noise free)")                                           # a cut metric value
cols[1].radio("φ0 of P0", ["none", "saturation"], key="planted_radio")             # "saturatio/n"
cols[2].text_input("a label long enough to wrap onto a second line here", key="planted_a")
cols[3].text_input("short", key="planted_b")                                       # pushed out of line
left, _ = st.columns([0.3, 0.7])
left.pills("estimators", ["Hansen (exact ψ)", "Hansen (paper's ψ, 6.11)", "direct method"],
           selection_mode="multi", key="planted_pills")                          # the last one cut
st.latex(r"\theta_{i+1} = \theta_i - \gamma\, H_i^{-1} V_N'(\theta_i),\qquad "
         r"H_i = \frac{1}{N}\sum_{t=1}^{N} \psi_t(\theta_i)\,\psi_t(\theta_i)^{\mathsf T}"
         r"\qquad\qquad\qquad\qquad\qquad\qquad\qquad\qquad\qquad\qquad\qquad\qquad")  # wider than the page
fig = make_subplots(rows=1, cols=3, horizontal_spacing=0.01)
for col in (1, 2, 3):
    fig.add_trace(go.Scatter(x=[0, 1], y=[0, 1]), 1, col)
    fig.update_xaxes(title_text="noise level σ² and SNR of this study", row=1, col=col)  # overlapping
st.plotly_chart(fig)
# chart text (issue 23 item 3): a 9 px annotation, tick labels run together, a subplot title
# under the toolbar (no top margin)
small = make_subplots(rows=1, cols=2, subplot_titles=("left", "a title under plotly's toolbar"))
small.add_trace(go.Bar(x=["a long category label", "another long category label", "a third long one"],
                       y=[1, 2, 3]), 1, 1)
small.add_trace(go.Scatter(x=[0, 1], y=[0, 1]), 1, 2)
small.update_xaxes(tickangle=0, row=1, col=1)
small.add_annotation(x=0.5, y=0.5, xref="x2", yref="y2", text="9 px", font=dict(size=9), showarrow=False)
small.update_layout(margin=dict(t=18), width=700)
st.plotly_chart(small, use_container_width=False)
# a legend on the x axis's title (issue 23 item 6: the pole map's and the backlash plot's were close)
covered = go.Figure(go.Scatter(x=[0, 1], y=[0, 1], name="a legend entry on the axis title"))
covered.update_xaxes(title_text="the x axis title under the legend")
covered.update_layout(legend=dict(orientation="h", y=-0.08, yanchor="top", x=0), showlegend=True, height=300)
st.plotly_chart(covered)
