"""The SLAM role: a gmapping-style RBPF (``rbpf``, its numba ``kernels``), the
service process that runs one filter per actor session (``service``,
``sessions``), and the pose sources an env plugs in: over Zenoh (``client``)
or in process (``local``). Imports only ``curiosity_mapper.common``."""
