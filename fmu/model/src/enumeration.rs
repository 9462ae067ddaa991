//! Enumerations declared once: each item's public name (scenario files, the command line, CSV
//! names), its code (the FMU's Enumeration value, the FMU state, a ground station's parameter
//! value) and its description (the modelDescription item, the docs). Everything that names or
//! numbers an item reads it from here.

/// An enumeration's declaration: its type name (the FMU's `<SimpleType>`), description and
/// items as (name, code, description).
#[derive(Clone, Copy, Debug)]
pub struct EnumInfo {
    pub type_name: &'static str,
    pub description: &'static str,
    pub items: &'static [(&'static str, i32, &'static str)],
}

impl EnumInfo {
    /// The item names as a phrase: "a, b or c".
    pub fn names(&self) -> String {
        let names: Vec<&str> = self.items.iter().map(|i| i.0).collect();
        match names.split_last() {
            Some((last, rest)) if !rest.is_empty() => format!("{} or {last}", rest.join(", ")),
            _ => names.concat(),
        }
    }

    /// The name of the item with this code.
    pub fn name_of(&self, code: i32) -> Option<&'static str> {
        self.items.iter().find(|i| i.1 == code).map(|i| i.0)
    }

    /// The code of the item with this name.
    pub fn code_of(&self, name: &str) -> Option<i32> {
        self.items.iter().find(|i| i.0 == name).map(|i| i.1)
    }

    /// The lowest and highest code.
    pub fn code_range(&self) -> (i32, i32) {
        let codes = self.items.iter().map(|i| i.1);
        (codes.clone().min().unwrap_or(0), codes.max().unwrap_or(0))
    }
}

/// A Rust enum with a declaration: `ALL` lists the values in the order of `INFO.items`.
pub trait Enumerated: Copy + PartialEq + Sized + 'static {
    const INFO: EnumInfo;
    const ALL: &'static [Self];

    fn index(self) -> usize {
        Self::ALL
            .iter()
            .position(|v| *v == self)
            .expect("ALL lists every value")
    }
    fn name(self) -> &'static str {
        Self::INFO.items[self.index()].0
    }
    fn code(self) -> i32 {
        Self::INFO.items[self.index()].1
    }
    fn description(self) -> &'static str {
        Self::INFO.items[self.index()].2
    }
    fn from_name(name: &str) -> Option<Self> {
        let i = Self::INFO.items.iter().position(|item| item.0 == name)?;
        Some(Self::ALL[i])
    }
    fn from_code(code: i32) -> Option<Self> {
        let i = Self::INFO.items.iter().position(|item| item.1 == code)?;
        Some(Self::ALL[i])
    }
    /// From a name or a code, as a command line or a scenario file gives it.
    fn parse(text: &str) -> Result<Self, String> {
        let text = text.trim();
        Self::from_name(text)
            .or_else(|| text.parse().ok().and_then(Self::from_code))
            .ok_or_else(|| {
                format!(
                    "'{text}' is not a {} ({})",
                    Self::INFO.type_name,
                    Self::INFO.names()
                )
            })
    }
}

/// Declares an enumeration: its type name, description, and per variant the public name, the
/// code and the description.
#[macro_export]
macro_rules! enumeration {
    ($ty:ty, $type_name:literal, $description:literal, [$($variant:expr => ($name:literal, $code:literal, $item:literal)),* $(,)?]) => {
        impl $crate::enumeration::Enumerated for $ty {
            const INFO: $crate::enumeration::EnumInfo = $crate::enumeration::EnumInfo {
                type_name: $type_name,
                description: $description,
                items: &[$(($name, $code, $item)),*],
            };
            const ALL: &'static [$ty] = &[$($variant),*];
        }
    };
}

/// Every enumeration of the model, for the FMU's type definitions and the docs.
pub const fn all() -> [EnumInfo; 6] {
    use crate::cdpm::{Method, TensionStatus};
    use crate::control::Law;
    use crate::params::{CuboidEnergy, Motion, Variant};
    [
        Variant::INFO,
        CuboidEnergy::INFO,
        Method::INFO,
        TensionStatus::INFO,
        Law::INFO,
        Motion::INFO,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Names and codes are unique within each enumeration, ALL matches the items, and each
    /// value's name and code lead back to it.
    #[test]
    fn every_enumeration_round_trips() {
        fn check<T: Enumerated + std::fmt::Debug>() {
            assert_eq!(T::ALL.len(), T::INFO.items.len(), "{}", T::INFO.type_name);
            for (i, v) in T::ALL.iter().enumerate() {
                assert!(T::ALL[..i].iter().all(|w| w != v));
                assert_eq!(T::from_name(v.name()), Some(*v));
                assert_eq!(T::from_code(v.code()), Some(*v));
                assert_eq!(T::parse(&v.code().to_string()), Ok(*v));
                assert!(!v.description().is_empty(), "{v:?}");
            }
            assert!(T::parse("nonsense")
                .unwrap_err()
                .contains(T::INFO.type_name));
        }
        check::<crate::Variant>();
        check::<crate::CuboidEnergy>();
        check::<crate::cdpm::Method>();
        check::<crate::cdpm::TensionStatus>();
        check::<crate::Motion>();
        for info in all() {
            for (i, item) in info.items.iter().enumerate() {
                assert!(info.items[..i]
                    .iter()
                    .all(|j| j.0 != item.0 && j.1 != item.1));
            }
        }
        assert_eq!(
            crate::Variant::INFO.names(),
            "reduced, full or reduced_consistent"
        );
    }
}

#[cfg(test)]
mod docs {
    /// docs/model.md's table of enumerations says what the declarations say.
    #[test]
    fn the_docs_table_lists_every_item_with_its_code() {
        let text = include_str!("../../../docs/model.md");
        for info in super::all() {
            let row = text
                .lines()
                .find(|l| l.starts_with(&format!("| `{}`", info.type_name)))
                .unwrap_or_else(|| panic!("docs/model.md has no row for {}", info.type_name));
            let items: Vec<String> = info
                .items
                .iter()
                .map(|(name, code, _)| format!("{name} ({code})"))
                .collect();
            assert!(row.ends_with(&format!("| {} |", items.join(", "))), "{row}");
        }
    }
}
