//! The link model (see the module docs of transport).
