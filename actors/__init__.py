"""Thin Ray adapters over dextog_dist (sampler, verifier, learner, replay store).

Each actor is a plain class calling the library; ``ray.remote`` is applied at the call site in
the driver, so the same class is testable in-process. The actors arrive with the closed-loop
issue; this package exists now so the install layout is final.
"""
