//! LTI roles to lab roles (LTI 1.3 Core, section 5.3.7 "Roles claim", and the LIS
//! vocabulary of its appendix A.2): an instructor-like context role (Instructor,
//! its sub-roles such as TeachingAssistant, ContentDeveloper, Administrator) makes
//! an instructor, a Learner a student. Institution roles count only when the
//! launch carries no context role; system roles never make a lab role (a platform
//! administrator is not a lab admin).

use crate::lab::accounts::Role;

const MEMBERSHIP: &str = "http://purl.imsglobal.org/vocab/lis/v2/membership#";
const MEMBERSHIP_SUB: &str = "http://purl.imsglobal.org/vocab/lis/v2/membership/";
const INSTITUTION: &str = "http://purl.imsglobal.org/vocab/lis/v2/institution/person#";

/// Most roles read from one launch or roster entry.
pub const MAX_ROLES: usize = 64;

fn context_role(r: &str) -> Option<Role> {
    // The short forms are the deprecated simple names LTI 1.3 still allows for
    // context roles.
    let name = r
        .strip_prefix(MEMBERSHIP)
        .or_else(|| {
            r.strip_prefix(MEMBERSHIP_SUB)
                .map(|s| s.split('#').next().unwrap_or(s))
        })
        .unwrap_or(r);
    match name {
        "Instructor" | "ContentDeveloper" | "Administrator" => Some(Role::Instructor),
        "Learner" => Some(Role::Student),
        _ => None,
    }
}

fn institution_role(r: &str) -> Option<Role> {
    match r.strip_prefix(INSTITUTION)? {
        "Faculty" | "Instructor" => Some(Role::Instructor),
        "Student" | "Learner" => Some(Role::Student),
        _ => None,
    }
}

/// Why a launch's roles give no lab role.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RoleError {
    #[error("the launch names no role")]
    NoRole,
    /// The first few of the roles it names, joined.
    #[error(
        "none of the launch's roles ({0}) is one the lab knows: an Instructor, \
         ContentDeveloper or Administrator of the course, or a Learner"
    )]
    Unknown(String),
}

/// The lab role of a launch's roles; `Err` names why there is none.
pub fn lab_role(roles: &[String]) -> Result<Role, RoleError> {
    if roles.is_empty() {
        return Err(RoleError::NoRole);
    }
    let pick = |f: fn(&str) -> Option<Role>| roles.iter().filter_map(|r| f(r)).max();
    pick(context_role)
        .or_else(|| pick(institution_role))
        .ok_or_else(|| {
            let shown: Vec<&str> = roles.iter().take(5).map(String::as_str).collect();
            RoleError::Unknown(shown.join(", "))
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn context_roles_map_and_the_instructor_wins() {
        let learner = "http://purl.imsglobal.org/vocab/lis/v2/membership#Learner";
        let ta = "http://purl.imsglobal.org/vocab/lis/v2/membership/Instructor#TeachingAssistant";
        assert_eq!(lab_role(&r(&[learner])), Ok(Role::Student));
        assert_eq!(lab_role(&r(&[learner, ta])), Ok(Role::Instructor));
        assert_eq!(lab_role(&r(&["Instructor"])), Ok(Role::Instructor));
    }

    #[test]
    fn institution_roles_only_without_a_context_role() {
        let faculty = "http://purl.imsglobal.org/vocab/lis/v2/institution/person#Faculty";
        let learner = "http://purl.imsglobal.org/vocab/lis/v2/membership#Learner";
        assert_eq!(lab_role(&r(&[faculty])), Ok(Role::Instructor));
        assert_eq!(lab_role(&r(&[faculty, learner])), Ok(Role::Student));
    }

    #[test]
    fn missing_unknown_and_system_roles_are_refused() {
        assert!(lab_role(&[]).unwrap_err().to_string().contains("no role"));
        let sys = "http://purl.imsglobal.org/vocab/lis/v2/system/person#Administrator";
        let e = lab_role(&r(&[sys, "http://example.org/Janitor"]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("Janitor"), "{e}");
    }
}
