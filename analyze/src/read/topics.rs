//! Which topic carries which role: `--topic` overrides, config defaults, and the schema name otherwise.

use std::collections::BTreeMap;
use std::str::FromStr;

use nullstiff_schemas::Role;

use crate::error::{AnalyzeError, Result};
use crate::topic::TopicInfo;

/// Which topic carries which role: `--topic ROLE=NAME` overrides; otherwise the channel's schema name
/// decides (a file with two channels of one type needs an override).
#[derive(Debug, Clone, Default)]
pub struct TopicMap {
    overrides: BTreeMap<Role, String>,
}

impl TopicMap {
    /// Parses `ROLE=NAME` entries such as `wrench=/ft/wrench`.
    pub fn parse(entries: &[String]) -> Result<Self> {
        let mut overrides = BTreeMap::new();
        for e in entries {
            let (role, topic) =
                nullstiff_schemas::parse_role_topic(e).map_err(|_| AnalyzeError::BadTopicMap(e.clone()))?;
            overrides.insert(role, topic);
        }
        Ok(Self { overrides })
    }

    /// Adds entries from a config file's `[topics]` table (`role = "name"`); flags win.
    pub fn with_defaults(mut self, table: &BTreeMap<String, String>) -> Result<Self> {
        for (role, topic) in table {
            let r = Role::from_str(role).map_err(|_| AnalyzeError::BadTopicMap(format!("{role}={topic}")))?;
            self.overrides.entry(r).or_insert_with(|| topic.clone());
        }
        Ok(self)
    }

    /// The topic of each role among `found` (those with messages; the first of a role where several
    /// carry it), the recorder's counters included.
    pub fn roles_in(&self, found: &[TopicInfo]) -> BTreeMap<Role, String> {
        let mut roles = BTreeMap::new();
        for t in found.iter().filter(|t| t.messages > 0) {
            let role = self.role_of(&t.topic, &t.schema).or_else(|| {
                Role::from_schema_name(&t.schema)
                    .filter(|r| *r == Role::RecorderStats && !self.overrides.contains_key(r))
            });
            if let Some(role) = role {
                roles.entry(role).or_insert_with(|| t.topic.clone());
            }
        }
        roles
    }

    /// The role a channel carries, if any.
    fn role_of(&self, topic: &str, schema: &str) -> Option<Role> {
        if let Some((role, _)) = self.overrides.iter().find(|(_, t)| t.as_str() == topic) {
            return Some(*role);
        }
        // The recorder's own statistics come from the summary metadata; the stream is not analysed.
        let role = Role::from_schema_name(schema).filter(|r| *r != Role::RecorderStats)?;
        // A role mapped explicitly to another topic ignores this one.
        if self.overrides.contains_key(&role) {
            None
        } else {
            Some(role)
        }
    }
}

/// A channel as the reader sees it.
#[derive(Debug, Clone)]
pub(super) struct ChannelInfo {
    pub(super) topic: String,
    pub(super) schema: String,
    pub(super) role: Option<Role>,
    /// The role of the schema's type, which picks its decoder.
    pub(super) schema_role: Option<Role>,
}

/// The channels of a file by id, each with the role the [`TopicMap`] gives it.
#[derive(Debug, Default)]
pub(super) struct Channels {
    /// The channels in the order they were first met, with their ids.
    infos: Vec<(u16, ChannelInfo)>,
    /// For each id up to the largest met, its place in `infos` plus one (zero for none): every
    /// message looks its channel up (at most 256 KiB, for an id of 65535).
    slots: Vec<u32>,
}

impl Channels {
    /// Whether channel `id` is known.
    pub(super) fn contains(&self, id: u16) -> bool {
        self.get(id).is_some()
    }

    /// Channel `id`, if known.
    #[inline]
    pub(super) fn get(&self, id: u16) -> Option<&ChannelInfo> {
        let slot = *self.slots.get(usize::from(id))?;
        Some(&self.infos.get(slot.checked_sub(1)? as usize)?.1)
    }

    /// Adds a channel, or replaces the one of its id, without checking for a second channel of its
    /// role (see [`Channels::check`]).
    pub(super) fn insert(&mut self, topics: &TopicMap, id: u16, topic: String, schema: String) {
        let role = topics.role_of(&topic, &schema);
        let schema_role = Role::from_schema_name(&schema);
        let info = ChannelInfo {
            topic,
            schema,
            role,
            schema_role,
        };
        let at = usize::from(id);
        if self.slots.len() <= at {
            self.slots.resize(at + 1, 0);
        }
        match self.slots[at].checked_sub(1) {
            Some(slot) => self.infos[slot as usize].1 = info,
            None => {
                self.infos.push((id, info));
                // At most 65536 channels, one per id.
                self.slots[at] = self.infos.len() as u32;
            }
        }
    }

    /// The channels in the order of their ids.
    fn by_id(&self) -> impl Iterator<Item = (u16, &ChannelInfo)> {
        self.slots
            .iter()
            .filter_map(|&slot| self.infos.get(slot.checked_sub(1)? as usize))
            .map(|(id, info)| (*id, info))
    }

    /// Fails if two channels carry one role by their schema alone: only an override can choose.
    pub(super) fn check(&self, topics: &TopicMap, path: &str) -> Result<()> {
        let mut seen: BTreeMap<Role, &str> = BTreeMap::new();
        for (_, c) in self.by_id() {
            if let Some(role) = c.role
                && !topics.overrides.contains_key(&role)
                && let Some(other) = seen.insert(role, &c.topic)
            {
                return Err(AnalyzeError::AmbiguousRole {
                    role,
                    topics: vec![other.to_string(), c.topic.clone()],
                    path: path.into(),
                });
            }
        }
        Ok(())
    }

    /// Every topic with its message count.
    pub(super) fn topics(&self, counts: &BTreeMap<u16, u64>) -> Vec<TopicInfo> {
        self.by_id()
            .map(|(id, c)| TopicInfo {
                topic: c.topic.clone(),
                schema: c.schema.clone(),
                messages: counts.get(&id).copied().unwrap_or(0),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use nullstiff_schemas::schema_name;

    use super::*;

    fn map(entries: &[&str]) -> Result<TopicMap> {
        TopicMap::parse(&entries.iter().map(|e| e.to_string()).collect::<Vec<_>>())
    }

    #[test]
    fn entries_need_a_known_role_and_an_equals_sign() {
        for bad in ["wrench", "force=/ft", "=/ft"] {
            assert!(
                matches!(map(&[bad]), Err(AnalyzeError::BadTopicMap(e)) if e == bad),
                "{bad}"
            );
        }
        let m = map(&[" wrench = /ft/wrench "]).unwrap();
        assert_eq!(m.overrides[&Role::Wrench], "/ft/wrench");
    }

    #[test]
    fn flags_win_over_config_defaults_and_a_bad_config_role_is_an_error() {
        let table = BTreeMap::from([
            ("wrench".to_string(), "/config/wrench".to_string()),
            ("tcp_pose".to_string(), "/config/pose".to_string()),
        ]);
        let m = map(&["wrench=/flag/wrench"])
            .unwrap()
            .with_defaults(&table)
            .unwrap();
        assert_eq!(m.overrides[&Role::Wrench], "/flag/wrench");
        assert_eq!(m.overrides[&Role::TcpPose], "/config/pose");
        let bad = BTreeMap::from([("force".to_string(), "/x".to_string())]);
        let err = TopicMap::default().with_defaults(&bad).unwrap_err();
        assert!(matches!(err, AnalyzeError::BadTopicMap(e) if e == "force=/x"));
    }

    #[test]
    fn a_role_comes_from_the_override_else_from_the_schema() {
        let wrench = schema_name(Role::Wrench);
        let m = map(&["wrench=/ft"]).unwrap();
        assert_eq!(m.role_of("/ft", "any/msg/Type"), Some(Role::Wrench));
        // Mapped elsewhere, a channel of the role's schema carries nothing.
        assert_eq!(m.role_of("/other", wrench), None);
        assert_eq!(
            m.role_of("/pose", schema_name(Role::TcpPose)),
            Some(Role::TcpPose)
        );
        assert_eq!(m.role_of("/unknown", "std_msgs/msg/String"), None);
        // The recorder's statistics are read from the summary, not as a stream.
        assert_eq!(m.role_of("/stats", schema_name(Role::RecorderStats)), None);
    }

    #[test]
    fn each_role_has_the_topic_that_carries_it_with_messages_the_recorders_counters_included() {
        let info = |topic: &str, role: Role, messages| TopicInfo {
            topic: topic.into(),
            schema: schema_name(role).into(),
            messages,
        };
        let found = [
            info("/ft", Role::Wrench, 10),
            info("/pose", Role::TcpPose, 10),
            info("/displacement", Role::TcpDisplacement, 0),
            info("/stats", Role::RecorderStats, 2),
        ];
        let roles = TopicMap::default().roles_in(&found);
        assert_eq!(roles[&Role::Wrench], "/ft");
        assert_eq!(roles[&Role::TcpPose], "/pose");
        assert_eq!(roles[&Role::RecorderStats], "/stats");
        // A channel without messages carries nothing.
        assert!(!roles.contains_key(&Role::TcpDisplacement));
        let mapped = map(&["wrench=/other"]).unwrap().roles_in(&found);
        assert!(!mapped.contains_key(&Role::Wrench));
    }

    #[test]
    fn two_channels_of_one_schema_are_ambiguous_unless_an_override_chooses() {
        let wrench = schema_name(Role::Wrench).to_string();
        let none = TopicMap::default();
        let mut channels = Channels::default();
        channels.insert(&none, 1, "/a".into(), wrench.clone());
        channels.insert(&none, 2, "/b".into(), wrench.clone());
        let err = channels.check(&none, "f.mcap").unwrap_err();
        assert!(matches!(
            err,
            AnalyzeError::AmbiguousRole { role: Role::Wrench, topics, .. } if topics == ["/a", "/b"]
        ));
        let chosen = map(&["wrench=/b"]).unwrap();
        let mut channels = Channels::default();
        channels.insert(&chosen, 1, "/a".into(), wrench.clone());
        channels.insert(&chosen, 2, "/b".into(), wrench);
        channels.check(&chosen, "f.mcap").unwrap();
        assert_eq!(channels.get(1).unwrap().role, None);
        assert_eq!(channels.get(2).unwrap().role, Some(Role::Wrench));
        let topics = channels.topics(&BTreeMap::from([(2, 5)]));
        assert_eq!(topics[0].messages, 0);
        assert_eq!(topics[1].messages, 5);
    }
}
