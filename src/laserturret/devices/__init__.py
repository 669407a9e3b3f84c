"""Device drivers: one interface module per role, one package per device."""
