"""Properties (7.3.3): the handles that give actions their meaning.

:func:`aer_robot.properties.registry.default_registry` returns a copy of the registry with
every shipped property; users add their own classes with ``registry.register(MyProperty)``
or composites from files. The package itself imports nothing, so that importing one
property module does not import all of them.
"""
