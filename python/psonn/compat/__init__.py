"""Drop-ins for other swarm libraries' APIs: :mod:`psonn.compat.pyswarms`."""
