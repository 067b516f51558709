//! Wire types and service stubs of the bemdem gRPC API, package `bemdem.v1`.
//!
//! Generated at build time from `proto/bemdem/v1/*.proto` by protox and tonic-prost-build.
//! Domain conversions live in `dem-runner`'s server module, not here: this crate is the wire.

/// Package `bemdem.v1`: the versioned job service.
pub mod v1 {
    #![allow(missing_docs, unreachable_pub, clippy::all, clippy::pedantic)]
    tonic::include_proto!("bemdem.v1");
}

/// Encoded `FileDescriptorSet` of every bemdem proto file, for the gRPC reflection service.
pub const FILE_DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/bemdem_descriptor.bin"));

#[cfg(test)]
mod tests {
    use super::FILE_DESCRIPTOR_SET;
    use super::v1::ServerInfo;
    use prost::Message;

    #[test]
    fn server_info_encodes_and_decodes_unchanged() {
        let info = ServerInfo { name: "dem-runner".into(), version: "0.1.0".into(), store_schema_version: 1 };
        let bytes = info.encode_to_vec();
        assert_eq!(ServerInfo::decode(bytes.as_slice()).unwrap(), info);
    }

    #[test]
    fn descriptor_set_names_the_versioned_package() {
        // The descriptor must hold the package name, or reflection clients see nothing.
        let needle = b"bemdem.v1";
        assert!(FILE_DESCRIPTOR_SET.windows(needle.len()).any(|w| w == needle));
    }
}
