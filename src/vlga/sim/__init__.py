"""A closed loop without CARLA: leaderboard agents driven through the embedded synthetic world and scored
like Bench2Drive (`vlga drive`).

Layers: ``vehicle`` (kinematic bicycle), ``routes`` (scenes -> routes and the leaderboard's global plan),
``world`` (scripted agents + the ego), ``sensors`` (the agent's sensors as ``input_data``), ``criteria``
(route completion and infractions), ``results`` (the leaderboard's JSON), ``expert`` (the privileged
baseline), ``video`` and ``drive`` (the loop and CLI). Sits beside `vlga.closed_loop`; nothing below imports it.
"""
