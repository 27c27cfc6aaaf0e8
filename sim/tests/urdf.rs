//! The typed constants of `sim::isir()` and `sim::limits_set_a()` are the shipped URDF,
//! sim/urdf/lwr4plus.urdf, parsed with urdf-rs.

use sim::{isir, limits_set_a};

#[test]
fn constants_match_the_urdf() {
    let robot = urdf_rs::read_from_string(include_str!("../urdf/lwr4plus.urdf")).unwrap();
    let chain = isir();
    let limits = limits_set_a();
    assert_eq!(robot.joints.len(), 7);
    for (i, joint) in robot.joints.iter().enumerate() {
        assert_eq!(joint.parent.link, format!("lwr_link_{i}"));
        assert_eq!(joint.child.link, format!("lwr_link_{}", i + 1));
        for k in 0..3 {
            assert!(
                (joint.origin.xyz[k] - chain.joints[i].origin[k]).abs() < 1e-12,
                "joint {i} origin"
            );
            assert!(
                (joint.axis.xyz[k] - chain.joints[i].axis[k]).abs() < 1e-12,
                "joint {i} axis"
            );
        }
        assert!((joint.limit.upper - limits.position[i]).abs() < 1e-6);
        assert!((joint.limit.lower + limits.position[i]).abs() < 1e-6);
        assert!((joint.limit.velocity - limits.velocity[i]).abs() < 1e-6);
        assert!((joint.limit.effort - limits.torque[i]).abs() < 1e-12);

        let link = robot
            .links
            .iter()
            .find(|l| l.name == joint.child.link)
            .unwrap();
        let inertial = &link.inertial;
        let expected = &chain.links[i];
        assert!(
            (inertial.mass.value - expected.mass).abs() < 1e-12,
            "link {} mass",
            i + 1
        );
        for k in 0..3 {
            assert!(
                (inertial.origin.xyz[k] - expected.com[k]).abs() < 1e-12,
                "link {} com",
                i + 1
            );
        }
        let inertia = &inertial.inertia;
        let m = expected.inertia;
        for (urdf, ours) in [
            (inertia.ixx, m[(0, 0)]),
            (inertia.iyy, m[(1, 1)]),
            (inertia.izz, m[(2, 2)]),
            (inertia.ixy, m[(0, 1)]),
            (inertia.ixz, m[(0, 2)]),
            (inertia.iyz, m[(1, 2)]),
        ] {
            assert!(
                (urdf - ours).abs() < 1e-15,
                "link {} inertia {urdf} vs {ours}",
                i + 1
            );
        }
    }
}

#[test]
fn each_link_is_drawn_from_its_joint_to_the_next() {
    // The visuals Foxglove's URDF layer draws (and server/src/scene.rs draws the same): a
    // cylinder along each link's z axis, from its origin to the next joint's origin.
    let robot = urdf_rs::read_from_string(sim::URDF).unwrap();
    let chain = isir();
    for (i, link) in robot.links.iter().enumerate() {
        assert_eq!(link.name, format!("lwr_link_{i}"));
        let [visual] = link.visual.as_slice() else {
            panic!("link {i}: one visual");
        };
        let urdf_rs::Geometry::Cylinder { length, .. } = visual.geometry else {
            panic!("link {i}: a cylinder");
        };
        if i < 7 {
            assert!(
                (length - chain.joints[i].origin.z).abs() < 1e-12,
                "link {i} length"
            );
        }
        assert!(
            (visual.origin.xyz[2] - length / 2.0).abs() < 1e-12,
            "link {i} centred"
        );
    }
}
