use super::*;
use rand_core::{RngCore, SeedableRng};

fn unit_quad_scene(device: &Device) -> Scene {
    // A unit square in z = 0 and a sphere of radius 0.5 at (0, 0, 3).
    let mut b = device.scene_builder().unwrap();
    let positions = [
        Vec3::new(-1.0, -1.0, 0.0),
        Vec3::new(1.0, -1.0, 0.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(-1.0, 1.0, 0.0),
    ];
    assert_eq!(b.add_triangles(&positions, &[[0, 1, 2], [0, 2, 3]]).unwrap(), 0);
    assert_eq!(b.add_spheres(&[Vec4::new(0.0, 0.0, 3.0, 0.5)]).unwrap(), 1);
    b.commit().unwrap()
}

#[test]
fn version_is_reported() {
    let device = Device::new().unwrap();
    let v = device.version();
    #[cfg(not(feature = "embree4"))]
    assert!((30000..40000).contains(&v), "Embree 3 expected, got {v}");
    #[cfg(feature = "embree4")]
    assert!((40000..50000).contains(&v), "Embree 4 expected, got {v}");
}

#[test]
fn known_hits() {
    let device = Device::new().unwrap();
    let scene = unit_quad_scene(&device);
    // Straight down onto the quad from z = 2 (below the sphere).
    let hit = scene.intersect(&Ray::new(Vec3::new(0.25, 0.5, 2.0), Vec3::NEG_Z)).unwrap();
    assert_eq!(hit.geometry_id, 0);
    assert!((hit.t - 2.0).abs() < 1e-5);
    assert!(hit.normal.normalize().z.abs() > 0.999);
    // Up the z axis from z = 1 hits the sphere's lower pole at z = 2.5.
    let hit = scene.intersect(&Ray::new(Vec3::new(0.0, 0.0, 1.0), Vec3::Z)).unwrap();
    assert_eq!((hit.geometry_id, hit.primitive_id), (1, 0));
    assert!((hit.t - 1.5).abs() < 1e-4, "t = {}", hit.t);
    assert!(hit.normal.normalize().z < -0.999);
    // Misses: beside the quad, and a segment that stops short.
    assert!(scene.intersect(&Ray::new(Vec3::new(3.0, 0.0, 2.0), Vec3::NEG_Z)).is_none());
    let short = Ray::segment(Vec3::new(0.0, 0.0, 2.0), Vec3::NEG_Z, 1.5);
    assert!(scene.intersect(&short).is_none());
}

#[test]
fn occlusion() {
    let device = Device::new().unwrap();
    let scene = unit_quad_scene(&device);
    let down = Vec3::NEG_Z;
    assert!(scene.occluded(&Ray::segment(Vec3::new(0.0, 0.0, 1.0), down, 2.0)));
    assert!(!scene.occluded(&Ray::segment(Vec3::new(0.0, 0.0, 1.0), down, 0.9)));
    assert!(!scene.occluded(&Ray::segment(Vec3::new(5.0, 0.0, 1.0), down, 10.0)));
    assert!(scene.occluded(&Ray::segment(Vec3::new(0.0, 0.0, 1.0), Vec3::Z, 10.0)));
}

#[test]
fn rays_embree_would_reject_miss_instead_of_aborting() {
    let device = Device::new().unwrap();
    let scene = unit_quad_scene(&device);
    let far = Vec3::new(0.0, 0.0, 2.0e19);
    let bad = [
        Ray::new(far, Vec3::NEG_Z),
        Ray::new(Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, 0.0, -3.0e18)),
        Ray::new(Vec3::new(f32::NAN, 0.0, 1.0), Vec3::NEG_Z),
        Ray::new(Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, f32::NAN, -1.0)),
        Ray { t_far: f32::NAN, ..Ray::new(Vec3::new(0.0, 0.0, 1.0), Vec3::NEG_Z) },
        Ray { t_near: f32::NAN, ..Ray::new(Vec3::new(0.0, 0.0, 1.0), Vec3::NEG_Z) },
    ];
    for ray in &bad {
        assert!(!ray.is_traceable(), "{ray:?}");
        assert!(scene.intersect(ray).is_none() && !scene.occluded(ray), "{ray:?}");
    }
    let good = Ray::new(Vec3::new(0.0, 0.0, 1.0e18), Vec3::NEG_Z);
    assert!(good.is_traceable() && scene.intersect(&good).is_some());
    let mut packet = [good; 4];
    packet[1] = bad[0];
    packet[3] = bad[2];
    let hits = scene.intersect_packet(&packet, &[true; 4], Coherence::Incoherent);
    assert_eq!(hits.map(|h| h.is_some()), [true, false, true, false]);
    let blocked = scene.occluded_packet(&packet, &[true; 4], Coherence::Incoherent);
    assert_eq!(blocked, [true, false, true, false]);
}

#[test]
fn bad_geometry_is_an_error_not_a_crash() {
    let device = Device::new().unwrap();
    let mut b = device.scene_builder().unwrap();
    let p = [Vec3::ZERO, Vec3::X, Vec3::new(f32::NAN, 0.0, 0.0)];
    assert!(b.add_triangles(&p, &[[0, 1, 2]]).is_err());
    assert!(b.add_triangles(&[Vec3::ZERO, Vec3::X, Vec3::Y], &[[0, 1, 3]]).is_err());
    assert!(b.add_spheres(&[Vec4::new(0.0, 0.0, 0.0, -1.0)]).is_err());
}

fn random_scene(device: &Device, rng: &mut rand_pcg::Pcg32) -> Scene {
    let mut f = || (rng.next_u32() as f32 / u32::MAX as f32) * 2.0 - 1.0;
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    for i in 0..200u32 {
        let c = Vec3::new(f(), f(), f()) * 4.0;
        for _ in 0..3 {
            positions.push(c + Vec3::new(f(), f(), f()) * 0.6);
        }
        triangles.push([3 * i, 3 * i + 1, 3 * i + 2]);
    }
    let spheres: Vec<Vec4> = (0..30)
        .map(|_| Vec4::new(f() * 4.0, f() * 4.0, f() * 4.0, 0.1 + 0.3 * f().abs()))
        .collect();
    let mut b = device.scene_builder().unwrap();
    b.add_triangles(&positions, &triangles).unwrap();
    b.add_spheres(&spheres).unwrap();
    b.commit().unwrap()
}

fn packets_agree_with_single_rays<const N: usize>()
where
    query::Width<N>: query::PacketWidth,
{
    let device = Device::new().unwrap();
    let mut rng = rand_pcg::Pcg32::seed_from_u64(7 + N as u64);
    let scene = random_scene(&device, &mut rng);
    let mut f = || (rng.next_u32() as f32 / u32::MAX as f32) * 2.0 - 1.0;
    let mut hits = 0;
    for packet in 0..10_000 / N {
        let rays: [Ray; N] = std::array::from_fn(|_| {
            let o = Vec3::new(f(), f(), f()) * 6.0;
            let d = Vec3::new(f(), f(), f()).normalize_or(Vec3::X);
            Ray::segment(o, d, 3.0 + 5.0 * f().abs())
        });
        let valid: [bool; N] = std::array::from_fn(|i| (i + packet) % 5 != 0);
        let coherence = if packet % 2 == 0 { Coherence::Coherent } else { Coherence::Incoherent };
        let packet_hits = scene.intersect_packet(&rays, &valid, coherence);
        let packet_occluded = scene.occluded_packet(&rays, &valid, coherence);
        for i in 0..N {
            if !valid[i] {
                assert!(packet_hits[i].is_none() && !packet_occluded[i]);
                continue;
            }
            let single = scene.intersect(&rays[i]);
            match (single, packet_hits[i]) {
                (None, None) => {}
                (Some(a), Some(b)) => {
                    hits += 1;
                    assert_eq!((a.geometry_id, a.primitive_id), (b.geometry_id, b.primitive_id));
                    assert!((a.t - b.t).abs() <= 1e-4 * a.t.max(1.0), "{a:?} vs {b:?}");
                }
                (a, b) => panic!("width {N}: single {a:?} vs packet {b:?}"),
            }
            assert_eq!(scene.occluded(&rays[i]), packet_occluded[i]);
            assert_eq!(single.is_some(), packet_occluded[i]);
        }
    }
    assert!(hits > 500, "too few hits ({hits}) for the comparison to mean anything");
}

#[test]
fn packets_of_4_agree_with_single_rays() {
    packets_agree_with_single_rays::<4>();
}

#[test]
fn packets_of_8_agree_with_single_rays() {
    packets_agree_with_single_rays::<8>();
}

#[test]
fn packets_of_16_agree_with_single_rays() {
    packets_agree_with_single_rays::<16>();
}

#[test]
fn committed_scene_is_shared_across_threads() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<Scene>();
    let device = Device::new().unwrap();
    let scene = unit_quad_scene(&device);
    let counts: Vec<usize> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..2)
            .map(|k| {
                let scene = &scene;
                s.spawn(move || {
                    (0..1000)
                        .filter(|i| {
                            let x = (*i as f32 / 1000.0) * 4.0 - 2.0 + k as f32 * 1e-3;
                            scene
                                .intersect(&Ray::new(Vec3::new(x, 0.0, 2.0), Vec3::NEG_Z))
                                .is_some()
                        })
                        .count()
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    // Half of the x range [-2, 2] lies over the quad [-1, 1].
    for c in counts {
        assert!((495..=505).contains(&c), "{c}");
    }
}

/// Embree must write nothing past the ray-hit buffers the wrapper hands it: Embree >= 4.3
/// appends `instPrimID` to every hit, which the `embree4-sys` bindings lack (see
/// `query::RayHitSlot`). A canary right after each buffer catches a layout mismatch.
#[test]
fn embree_writes_stay_inside_ray_hit_buffers() {
    #[repr(C)]
    struct Guarded<T> {
        slot: T,
        canary: [u32; 64],
    }
    const CANARY: u32 = 0x5EED_CAFE;
    fn assert_untouched<T>(g: &Guarded<T>, what: &str) {
        // Volatile: the write under test comes from C, behind the compiler's back.
        let changed: Vec<usize> = (0..g.canary.len())
            // SAFETY: reading an initialised element of a live array.
            .filter(|&i| unsafe { std::ptr::read_volatile(&g.canary[i]) } != CANARY)
            .collect();
        assert!(changed.is_empty(), "{what}: Embree wrote words {changed:?} past the buffer");
    }
    fn packet<const N: usize>(scene: &Scene)
    where
        query::Width<N>: query::PacketWidth,
    {
        use query::PacketWidth;
        let rays: [Ray; N] = std::array::from_fn(|i| {
            Ray::new(Vec3::new(-0.5 + i as f32 / N as f32, 0.25, 2.0), Vec3::NEG_Z)
        });
        let mask = <query::Width<N>>::valid_mask(&[true; N]);
        let mut g = Guarded { slot: <query::Width<N>>::ray_hit(&rays), canary: [CANARY; 64] };
        // SAFETY: the scene is live and committed.
        unsafe {
            <query::Width<N>>::intersect(scene.handle.raw, &mask, &mut g.slot, Coherence::Coherent)
        };
        assert!((0..N).all(|i| <query::Width<N>>::hit(&g.slot, i).is_some()));
        assert_untouched(&g, &format!("packet of {N}"));
    }

    let device = Device::new().unwrap();
    let scene = unit_quad_scene(&device);
    let ray = Ray::new(Vec3::new(0.25, 0.5, 2.0), Vec3::NEG_Z);
    let mut g = Guarded { slot: query::ray_hit1(&ray), canary: [CANARY; 64] };
    // SAFETY: the scene is live and committed.
    unsafe { query::trace1(scene.handle.raw, &mut g.slot) };
    assert!(query::hit1(&g.slot).is_some());
    assert_untouched(&g, "single ray");
    packet::<4>(&scene);
    packet::<8>(&scene);
    packet::<16>(&scene);
}

#[test]
fn instances_report_their_id_and_the_prototypes_ids_and_normal() {
    let device = Device::new().unwrap();
    let prototype = std::sync::Arc::new(unit_quad_scene(&device));
    let mut b = device.scene_builder().unwrap();
    let positions =
        [Vec3::new(50.0, 0.0, 0.0), Vec3::new(51.0, 0.0, 0.0), Vec3::new(50.0, 1.0, 0.0)];
    assert_eq!(b.add_triangles(&positions, &[[0, 1, 2]]).unwrap(), 0);
    // Two copies: one moved to x = 10, one turned 90° about x (the quad now in y = 0, its
    // normal along -y... as a normal transform: +z → -y) and moved to x = 20.
    let moved = glam::Mat4::from_translation(Vec3::new(10.0, 0.0, 0.0));
    let turned = glam::Mat4::from_translation(Vec3::new(20.0, 0.0, 0.0))
        * glam::Mat4::from_rotation_x(-std::f32::consts::FRAC_PI_2);
    assert_eq!(b.add_instance(&prototype, moved).unwrap(), 1);
    assert_eq!(b.add_instance(&prototype, turned).unwrap(), 2);
    assert!(b.add_instance(&prototype, glam::Mat4::ZERO).is_err());
    let scene = b.commit().unwrap();
    drop(prototype); // the top-level scene keeps it alive

    let hit = scene.intersect(&Ray::new(Vec3::new(10.25, 0.5, 2.0), Vec3::NEG_Z)).unwrap();
    assert_eq!((hit.instance_id, hit.geometry_id), (Some(1), 0));
    assert!((hit.t - 2.0).abs() < 1e-5);
    let hit = scene.intersect(&Ray::new(Vec3::new(50.2, 0.2, 1.0), Vec3::NEG_Z)).unwrap();
    assert_eq!((hit.instance_id, hit.geometry_id), (None, 0));
    // The turned quad lies in y = 0 at x = 20; its sphere copy is at y = -3... rotated: the
    // point (0, 0, 3) maps to (0, 3, 0) under −90° about x.
    let hit = scene.intersect(&Ray::new(Vec3::new(20.2, 2.0, 0.3), Vec3::NEG_Y)).unwrap();
    assert_eq!((hit.instance_id, hit.geometry_id), (Some(2), 0));
    assert!((hit.t - 2.0).abs() < 1e-4, "t = {}", hit.t);
    // Embree leaves Ng in the prototype's space: still along z there.
    let n = hit.normal.normalize();
    assert!(n.z.abs() > 0.999, "{n}");
    let hit = scene.intersect(&Ray::new(Vec3::new(20.0, 10.0, 0.0), Vec3::NEG_Y)).unwrap();
    assert_eq!((hit.instance_id, hit.geometry_id), (Some(2), 1));
    assert!((hit.t - 6.5).abs() < 1e-3, "t = {}", hit.t);
    // Packets see instances too.
    let rays = [Ray::new(Vec3::new(10.25, 0.5, 2.0), Vec3::NEG_Z); 8];
    let hits = scene.intersect_packet(&rays, &[true; 8], Coherence::Coherent);
    assert!(hits.iter().all(|h| h.is_some_and(|h| h.instance_id == Some(1))));
    assert!(scene.occluded(&Ray::segment(Vec3::new(10.25, 0.5, 2.0), Vec3::NEG_Z, 3.0)));
}

/// `is_traceable`'s two 4-wide tests are the component-wise rule: origin and direction
/// components within `MAX_RAY_COMPONENT`, `t_near` and `t_far` anything but NaN (infinities
/// included), whichever float holds the bad value.
#[test]
fn is_traceable_is_the_componentwise_rule() {
    let just_over = f32::from_bits(MAX_RAY_COMPONENT.to_bits() + 1);
    let values = [
        0.0,
        -0.0,
        1.0,
        -1.0,
        MAX_RAY_COMPONENT,
        -MAX_RAY_COMPONENT,
        just_over,
        -2.0e19,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::NAN,
        -f32::NAN,
    ];
    let mut refused = 0;
    for &a in &values {
        for &b in &values {
            for lane in 0..8 {
                let mut f = [0.5f32; 8];
                f[lane] = a;
                f[(lane + 3) % 8] = b;
                let ray = Ray {
                    origin: Vec3::new(f[0], f[1], f[2]),
                    t_near: f[3],
                    direction: Vec3::new(f[4], f[5], f[6]),
                    t_far: f[7],
                };
                let within = |x: f32| x.abs() <= MAX_RAY_COMPONENT;
                let expected = [f[0], f[1], f[2], f[4], f[5], f[6]].into_iter().all(within)
                    && !f[3].is_nan()
                    && !f[7].is_nan();
                assert_eq!(ray.is_traceable(), expected, "{ray:?}");
                refused += !expected as u32;
            }
        }
    }
    assert!(refused > 100, "{refused}");
}
