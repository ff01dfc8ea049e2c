//! The three bodies the loop follows, by role: the drill's marker (`tool`), the marker on the
//! robot's base (`rob`) and the patient's reference (`pat`). One value for each, named, where a
//! positional array would leave the reader to remember which index is which.

/// One `T` for each of the loop's three bodies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct ByRole<T> {
    /// The drill's marker (`tool`).
    pub drill: T,
    /// The marker on the robot's base (`rob`).
    pub robot_base: T,
    /// The patient's reference (`pat`).
    pub patient: T,
}

impl<T> ByRole<T> {
    /// The three in the order of the supervisor's marker checks: drill, robot base, patient.
    pub fn in_order(&self) -> [&T; 3] {
        [&self.drill, &self.robot_base, &self.patient]
    }

    /// `f` of each.
    pub fn map<U>(&self, mut f: impl FnMut(&T) -> U) -> ByRole<U> {
        ByRole {
            drill: f(&self.drill),
            robot_base: f(&self.robot_base),
            patient: f(&self.patient),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_keeps_each_value_in_its_role() {
        let r = ByRole {
            drill: 1,
            robot_base: 2,
            patient: 3,
        };
        let m = r.map(|v| v * 10);
        assert_eq!((m.drill, m.robot_base, m.patient), (10, 20, 30));
        assert_eq!(r.in_order(), [&1, &2, &3]);
    }
}
