//! The frame loader on arbitrary bytes: a frame or an error naming it,
//! never a panic; a decoded frame has width x height pixels in 0..=255.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::path::Path::new("frame_000000.png");
    if let Ok((frame, _)) = spaghetti::recording::decode_frame(data, path, 0) {
        assert_eq!(frame.pixels.len(), (frame.width * frame.height) as usize);
        assert!(frame.pixels.iter().all(|p| (0.0..=255.0).contains(p)));
    }
});
