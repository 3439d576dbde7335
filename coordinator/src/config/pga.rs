//! `[pga]`: policy-gradient assistance, the learner's hyperparameters among its keys.

use super::ConfigError;
use elites_common::td3::{Td3Config, Td3Error};
use serde::de::{self, DeserializeSeed, MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};
use std::sync::OnceLock;

/// Policy-gradient assistance: replay buffer, TD3 twin critics and greedy actor at the
/// coordinator, policy-gradient offspring (thesis Algorithm 6, Table A.2).
///
/// The learner's hyperparameters are one [`Td3Config`], defaults included, but its keys
/// are written in `[pga]` itself (`pga.critic_lr`, not `pga.td3.critic_lr`): that is the
/// form of every stored run config, shipped config and `--set` override, and nothing
/// else is accepted. serde does not support `flatten` together with
/// `deny_unknown_fields`, and through `flatten` a value of the wrong type would be
/// reported at `pga` rather than at its key, so `Deserialize` is written by hand: it
/// reads PGA's own keys, hands each key [`Td3Config`] reads to [`Td3Config`]'s own
/// `Deserialize` as the key is met (so that an error names it), and refuses any other
/// key as serde does, naming it and listing the known ones. `Serialize` is derived with
/// `flatten`, which writes the same flat table, keys in the same order, as before.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PgaConfig {
    /// Turns PGA-MAP-Elites on; off, the run is CVT-MAP-Elites with Iso+LineDD only.
    pub enabled: bool,
    /// Share of each generation's offspring made by the policy-gradient emitter (the
    /// greedy actor included): `round(pg_ratio * batch_size)`, the rest Iso+LineDD.
    pub pg_ratio: f64,
    /// Replay buffer capacity in transitions (`N_buff`).
    pub replay_capacity: usize,
    /// The learner's hyperparameters, keys of `[pga]` (see above).
    #[serde(flatten)]
    pub td3: Td3Config,
    /// Learner threads for the policy-gradient offspring (0: one per core). Results do
    /// not depend on it.
    pub threads: usize,
}

impl Default for PgaConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            pg_ratio: 0.5,
            replay_capacity: 1_000_000,
            td3: Td3Config::default(),
            threads: 0,
        }
    }
}

/// PGA's own keys of `[pga]`, those not of [`Td3Config`].
const PGA_OWN_KEYS: [&str; 4] = ["enabled", "pg_ratio", "replay_capacity", "threads"];

/// The keys [`Td3Config`]'s derived `Deserialize` reads, in their order of declaration:
/// the field names it hands to `Deserializer::deserialize_struct`, caught by a
/// deserializer that fails with them.
fn td3_keys() -> &'static [&'static str] {
    #[derive(Debug)]
    struct Asked(Option<&'static [&'static str]>);
    impl std::fmt::Display for Asked {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str("not a struct")
        }
    }
    impl std::error::Error for Asked {}
    impl de::Error for Asked {
        fn custom<T: std::fmt::Display>(_: T) -> Self {
            Self(None)
        }
    }
    struct AskFields;
    impl<'de> Deserializer<'de> for AskFields {
        type Error = Asked;
        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Asked> {
            Err(Asked(None))
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Asked> {
            Err(Asked(Some(fields)))
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes
            byte_buf option unit unit_struct newtype_struct seq tuple tuple_struct map enum
            identifier ignored_any
        }
    }
    match Td3Config::deserialize(AskFields) {
        Err(Asked(Some(fields))) => fields,
        _ => unreachable!("Td3Config derives Deserialize for a struct"),
    }
}

/// Every key of `[pga]`: PGA's own, then the learner's.
fn pga_keys() -> &'static [&'static str] {
    static KEYS: OnceLock<Vec<&'static str>> = OnceLock::new();
    KEYS.get_or_init(|| {
        PGA_OWN_KEYS
            .into_iter()
            .chain(td3_keys().iter().copied())
            .collect()
    })
}

impl<'de> Deserialize<'de> for PgaConfig {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_map(PgaVisitor)
    }
}

/// Reads `[pga]`: see [`PgaConfig`].
struct PgaVisitor;

impl<'de> Visitor<'de> for PgaVisitor {
    type Value = PgaConfig;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the table `pga`")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<PgaConfig, A::Error> {
        let mut config = PgaConfig::default();
        let mut td3 = toml::Table::new();
        while let Some(key) = map.next_key::<String>()? {
            match key.as_str() {
                "enabled" => config.enabled = map.next_value()?,
                "pg_ratio" => config.pg_ratio = map.next_value()?,
                "replay_capacity" => config.replay_capacity = map.next_value()?,
                "threads" => config.threads = map.next_value()?,
                k if td3_keys().contains(&k) => {
                    let value = map.next_value_seed(Td3Value(k))?;
                    td3.insert(key, value);
                }
                _ => return Err(de::Error::unknown_field(&key, pga_keys())),
            }
        }
        config.td3 = Td3Config::deserialize(toml::Value::Table(td3))
            .map_err(|e| de::Error::custom(e.message()))?;
        Ok(config)
    }
}

/// The value of the learner's key `.0`, checked as [`Td3Config`] reads it, so that an
/// error is raised while this key is being read and names it.
struct Td3Value<'a>(&'a str);

impl<'de> DeserializeSeed<'de> for Td3Value<'_> {
    type Value = toml::Value;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<toml::Value, D::Error> {
        let value = toml::Value::deserialize(deserializer)?;
        let one = toml::Table::from_iter([(self.0.to_owned(), value.clone())]);
        Td3Config::deserialize(toml::Value::Table(one))
            .map_err(|e| de::Error::custom(e.message()))?;
        Ok(value)
    }
}

impl PgaConfig {
    /// Offspring of a generation of `batch_size` made by the policy-gradient emitter,
    /// the greedy actor included.
    pub fn pg_offspring(&self, batch_size: usize) -> usize {
        if !self.enabled {
            return 0;
        }
        ((self.pg_ratio * batch_size as f64).round() as usize).min(batch_size)
    }

    pub(super) fn validate(&self) -> Result<(), ConfigError> {
        if !(self.pg_ratio.is_finite() && (0.0..=1.0).contains(&self.pg_ratio)) {
            return Err(ConfigError::key("pga.pg_ratio", "must be in [0, 1]"));
        }
        if self.replay_capacity == 0 {
            return Err(ConfigError::key(
                "pga.replay_capacity",
                "must be at least 1",
            ));
        }
        self.td3.validate().map_err(|e| match e {
            Td3Error::Invalid { name, .. } => ConfigError::invalid(&format!("pga.{name}"), e),
            other => ConfigError::invalid("pga", other),
        })
    }
}
