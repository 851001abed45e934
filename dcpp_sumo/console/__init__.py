"""The operator console: people answer a live co-simulation's requests for assistance in a
browser, through the same control centre as the simulated operators (``docs/console.md``).

Needs the ``console`` extra (Starlette, uvicorn, websockets); nothing below ``console`` imports
it. ``runner`` runs one scenario, ``study`` a participant's list of them; ``server`` is the web
side, ``live`` the simulation's side, ``hub`` what passes between their threads, ``protocol``
the messages, ``scene`` what the page draws, ``pacing`` the wall-clock pace.
"""
