//! Robot driver trait and backends.
