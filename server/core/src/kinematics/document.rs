//! A URDF read once (with `roxmltree`, fast on large files): the links and
//! joints the model, the link tree and the written-back URDFs need, with
//! where each element sits in the text. Written-back URDFs splice into the
//! original text, so everything else (gazebo tags, transmissions, meshes,
//! comments) is kept as it was.

use std::ops::Range;

use super::model::ModelError;

/// A URDF joint's `type`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UrdfJointType {
    Revolute,
    Continuous,
    Prismatic,
    Fixed,
    Floating,
    Planar,
    Spherical,
}

impl UrdfJointType {
    pub fn name(self) -> &'static str {
        match self {
            UrdfJointType::Revolute => "revolute",
            UrdfJointType::Continuous => "continuous",
            UrdfJointType::Prismatic => "prismatic",
            UrdfJointType::Fixed => "fixed",
            UrdfJointType::Floating => "floating",
            UrdfJointType::Planar => "planar",
            UrdfJointType::Spherical => "spherical",
        }
    }
    fn parse(s: &str) -> Option<UrdfJointType> {
        Some(match s {
            "revolute" => UrdfJointType::Revolute,
            "continuous" => UrdfJointType::Continuous,
            "prismatic" => UrdfJointType::Prismatic,
            "fixed" => UrdfJointType::Fixed,
            "floating" => UrdfJointType::Floating,
            "planar" => UrdfJointType::Planar,
            "spherical" => UrdfJointType::Spherical,
            _ => return None,
        })
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct UrdfLink {
    pub name: String,
    pub has_visual: bool,
    /// The `<link …>…</link>` (or `<link …/>`) element in the text.
    pub(crate) span: Range<usize>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct UrdfJoint {
    pub name: String,
    pub kind: UrdfJointType,
    pub parent: String,
    pub child: String,
    /// `<origin xyz rpy>` (zeros when absent).
    pub xyz: [f64; 3],
    pub rpy: [f64; 3],
    /// `<axis xyz>` (x when absent, as URDF says).
    pub axis: [f64; 3],
    /// `<limit lower upper velocity>` (0 when absent).
    pub lower: f64,
    pub upper: f64,
    pub velocity: f64,
    pub(crate) span: Range<usize>,
    pub(crate) origin_span: Option<Range<usize>>,
}

/// A parsed URDF and its text.
#[derive(Debug, Clone)]
pub struct UrdfDocument {
    pub text: String,
    pub links: Vec<UrdfLink>,
    pub joints: Vec<UrdfJoint>,
}

fn parse_error(message: impl Into<String>) -> ModelError {
    ModelError::UrdfParse(message.into())
}

/// "x y z" → three numbers.
fn three(
    node: roxmltree::Node<'_, '_>,
    attribute: &str,
    default: [f64; 3],
    owner: &str,
) -> Result<[f64; 3], ModelError> {
    let Some(text) = node.attribute(attribute) else {
        return Ok(default);
    };
    let values: Vec<f64> = text
        .split_whitespace()
        .map(str::parse)
        .collect::<Result<_, _>>()
        .map_err(|_| parse_error(format!("`{owner}`: {attribute}=\"{text}\" is not three numbers")))?;
    <[f64; 3]>::try_from(values)
        .map_err(|_| parse_error(format!("`{owner}`: {attribute}=\"{text}\" is not three numbers")))
}

fn number(node: roxmltree::Node<'_, '_>, attribute: &str, owner: &str) -> Result<f64, ModelError> {
    match node.attribute(attribute) {
        None => Ok(0.0),
        Some(text) => text
            .trim()
            .parse()
            .map_err(|_| parse_error(format!("`{owner}`: {attribute}=\"{text}\" is not a number"))),
    }
}

fn child<'a, 'i>(node: roxmltree::Node<'a, 'i>, tag: &str) -> Option<roxmltree::Node<'a, 'i>> {
    node.children().find(|c| c.has_tag_name(tag))
}

fn link_of(node: roxmltree::Node<'_, '_>, tag: &str, joint: &str) -> Result<String, ModelError> {
    child(node, tag)
        .and_then(|c| c.attribute("link"))
        .map(str::to_string)
        .ok_or_else(|| parse_error(format!("joint `{joint}` has no <{tag} link=…>")))
}

fn fmt3(v: [f64; 3]) -> String {
    format!("{} {} {}", v[0], v[1], v[2])
}

impl UrdfDocument {
    pub fn parse(text: &str) -> Result<UrdfDocument, ModelError> {
        let doc = roxmltree::Document::parse(text).map_err(|e| parse_error(e.to_string()))?;
        let robot = doc.root_element();
        if !robot.has_tag_name("robot") {
            return Err(parse_error(format!(
                "the root element is <{}>, not <robot>",
                robot.tag_name().name()
            )));
        }
        let mut links = Vec::new();
        let mut joints = Vec::new();
        for node in robot.children().filter(|n| n.is_element()) {
            match node.tag_name().name() {
                "link" => links.push(UrdfLink {
                    name: node
                        .attribute("name")
                        .ok_or_else(|| parse_error("a <link> has no name"))?
                        .to_string(),
                    has_visual: child(node, "visual").is_some(),
                    span: node.range(),
                }),
                "joint" => {
                    let name = node
                        .attribute("name")
                        .ok_or_else(|| parse_error("a <joint> has no name"))?
                        .to_string();
                    let kind = node.attribute("type").unwrap_or("");
                    let kind = UrdfJointType::parse(kind)
                        .ok_or_else(|| parse_error(format!("joint `{name}` has type `{kind}`")))?;
                    let origin = child(node, "origin");
                    let (xyz, rpy) = match origin {
                        Some(o) => (three(o, "xyz", [0.0; 3], &name)?, three(o, "rpy", [0.0; 3], &name)?),
                        None => ([0.0; 3], [0.0; 3]),
                    };
                    let axis = match child(node, "axis") {
                        Some(a) => three(a, "xyz", [1.0, 0.0, 0.0], &name)?,
                        None => [1.0, 0.0, 0.0],
                    };
                    let (lower, upper, velocity) = match child(node, "limit") {
                        Some(l) => (
                            number(l, "lower", &name)?,
                            number(l, "upper", &name)?,
                            number(l, "velocity", &name)?,
                        ),
                        None => (0.0, 0.0, 0.0),
                    };
                    joints.push(UrdfJoint {
                        parent: link_of(node, "parent", &name)?,
                        child: link_of(node, "child", &name)?,
                        name,
                        kind,
                        xyz,
                        rpy,
                        axis,
                        lower,
                        upper,
                        velocity,
                        span: node.range(),
                        origin_span: origin.map(|o| o.range()),
                    });
                }
                _ => {}
            }
        }
        Ok(UrdfDocument {
            text: text.to_string(),
            links,
            joints,
        })
    }

    pub fn joint(&self, name: &str) -> Option<&UrdfJoint> {
        self.joints.iter().find(|j| j.name == name)
    }

    /// The text with `(range, replacement)` edits applied (ranges disjoint).
    pub(crate) fn spliced(&self, mut edits: Vec<(Range<usize>, String)>) -> String {
        edits.sort_by_key(|(r, _)| r.start);
        let mut out = String::with_capacity(self.text.len() + edits.iter().map(|(_, s)| s.len()).sum::<usize>());
        let mut at = 0;
        for (range, replacement) in edits {
            out.push_str(&self.text[at..range.start]);
            out.push_str(&replacement);
            at = range.end;
        }
        out.push_str(&self.text[at..]);
        out
    }

    /// An `<origin>` element for a joint.
    pub(crate) fn origin_element(xyz: [f64; 3], rpy: [f64; 3]) -> String {
        format!("<origin xyz=\"{}\" rpy=\"{}\"/>", fmt3(xyz), fmt3(rpy))
    }

    /// Inserts `inner` (elements) at the end of a link's element, opening
    /// an empty-element tag (`<link name="x"/>`) where needed.
    pub(crate) fn link_append(&self, link: &UrdfLink, inner: &str) -> (Range<usize>, String) {
        let element = &self.text[link.span.clone()];
        if let Some(open) = element.strip_suffix("/>") {
            (link.span.clone(), format!("{open}>{inner}</link>"))
        } else {
            // `</link>` closes it (whitespace allowed before `>`).
            let close = element.rfind("</").expect("a non-empty element has a closing tag");
            let at = link.span.start + close;
            (at..at, inner.to_string())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_and_errors_are_those_of_urdf() {
        let d = UrdfDocument::parse(
            r#"<robot name="r"><link name="a"/><link name="b"><visual/></link>
            <joint name="j" type="continuous"><parent link="a"/><child link="b"/></joint></robot>"#,
        )
        .unwrap();
        let j = d.joint("j").unwrap();
        assert_eq!((j.xyz, j.rpy, j.axis), ([0.0; 3], [0.0; 3], [1.0, 0.0, 0.0]));
        assert_eq!(j.kind, UrdfJointType::Continuous);
        assert!(!d.links[0].has_visual && d.links[1].has_visual);
        for (bad, why) in [
            ("<robot><joint name=\"j\" type=\"hinge\"/></robot>", "type `hinge`"),
            (
                "<robot><joint name=\"j\" type=\"fixed\"><child link=\"b\"/></joint></robot>",
                "no <parent",
            ),
            (
                "<robot><joint name=\"j\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/><origin xyz=\"1 2\"/></joint></robot>",
                "not three numbers",
            ),
            ("<model/>", "not <robot>"),
            ("", ""),
        ] {
            let e = UrdfDocument::parse(bad).unwrap_err().to_string();
            assert!(e.contains(why), "{bad}: {e}");
        }
    }

    #[test]
    fn appended_elements_keep_everything_else() {
        let text =
            "<robot name=\"r\"><!-- kept --><link name=\"a\"/><link name=\"b\">\n<inertial/></link><gazebo/></robot>";
        let d = UrdfDocument::parse(text).unwrap();
        let edits = d.links.iter().map(|l| d.link_append(l, "<visual/>")).collect();
        let out = d.spliced(edits);
        assert_eq!(
            out,
            "<robot name=\"r\"><!-- kept --><link name=\"a\"><visual/></link><link name=\"b\">\n<inertial/><visual/></link><gazebo/></robot>"
        );
        assert!(UrdfDocument::parse(&out).unwrap().links.iter().all(|l| l.has_visual));
    }
}
