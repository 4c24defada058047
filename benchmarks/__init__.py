"""Benchmarks and measurements of the service, one module per benchmark (not part of the runtime:
`service/` never imports this package; the `imos` command line registers them, imos_cli.py).

    runtime.py     `imos bench`: networks, rollout, end-to-end generate, and the others merged
    optimizer.py   the object optimizer against the authors' least-squares formulation
    http_api.py    POST /v1/motions and streams over loopback HTTP to a real server
    formats.py     what each output format adds to a request (`imos bench --formats-only`)
    loadtest.py    `imos loadtest`: closed-loop load, shedding, /healthz, RSS
    objects.py     `imos objects bench|check`: uploaded objects timed and measured

The HTTP ones need httpx, which the test extra installs (http_api.require_httpx says so).
"""
